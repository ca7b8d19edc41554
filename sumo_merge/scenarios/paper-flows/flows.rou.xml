<?xml version="1.0" encoding="UTF-8"?>
<!-- SUMO demand of the scenario profile "paper-flows" on the paper's road (sumo_net/merge.net.xml:
     the highway is lane 1 of "approach" and "merge", then lane 0 of "exit").
     hw.fill_*: the road filled at the episode's start, 11 cars (263 m / 23.28 m, NGSIM's mean
     headway of paper III-A) at random free positions of each edge (SUMO's departPos
     "random_free"), inserted in the first steps.
     hw.inflow: the road fed at its start at NGSIM's flow, 3600 x 9.01 / 23.28 = 1393 cars per hour
     (mean speed over mean headway), endless: each episode restarts SUMO and its demand.
     Every car enters at its own desired speed (departSpeed "desired"). SUMO draws the positions and
     the desired speeds from its random stream, which the env seeds anew every episode. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <route id="from_approach" edges="approach merge exit"/>
    <route id="from_merge" edges="merge exit"/>
    <route id="from_exit" edges="exit"/>
    <flow id="hw.fill_approach" type="highway" route="from_approach" begin="0" end="0.1" number="3" departLane="1" departPos="random_free" departSpeed="desired"/>
    <flow id="hw.fill_merge" type="highway" route="from_merge" begin="0" end="0.1" number="6" departLane="1" departPos="random_free" departSpeed="desired"/>
    <flow id="hw.fill_exit" type="highway" route="from_exit" begin="0" end="0.1" number="2" departLane="0" departPos="random_free" departSpeed="desired"/>
    <flow id="hw.inflow" type="highway" route="from_approach" begin="0" vehsPerHour="1393" departLane="1" departPos="base" departSpeed="desired"/>
</routes>
