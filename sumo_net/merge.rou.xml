<?xml version="1.0" encoding="UTF-8"?>
<!-- For viewing only: the mean initial state of the "paper" preset (ego on the ramp at 0 m, five
     highway cars at 50 (i-1) + 23.28 m, all at 9.01 m/s), driven here by SUMO's own car-following
     model. The environment does not read this file. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <route id="route_from_approach" edges="approach merge exit"/>
    <route id="route_from_merge" edges="merge exit"/>
    <route id="route_from_exit" edges="exit"/>
    <vehicle id="ego" type="ego" route="route_from_approach" depart="0" departLane="0" departPos="0" departSpeed="9.01"/>
    <vehicle id="hw.0" type="highway" route="route_from_approach" depart="0" departLane="1" departPos="23.28" departSpeed="9.01"/>
    <vehicle id="hw.1" type="highway" route="route_from_merge" depart="0" departLane="1" departPos="8.28" departSpeed="9.01"/>
    <vehicle id="hw.2" type="highway" route="route_from_merge" depart="0" departLane="1" departPos="58.28" departSpeed="9.01"/>
    <vehicle id="hw.3" type="highway" route="route_from_merge" depart="0" departLane="1" departPos="108.28" departSpeed="9.01"/>
    <vehicle id="hw.4" type="highway" route="route_from_exit" depart="0" departLane="0" departPos="10.28" departSpeed="9.01"/>
</routes>
