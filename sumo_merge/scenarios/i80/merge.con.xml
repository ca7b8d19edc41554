<?xml version="1.0" encoding="UTF-8"?>
<!-- i80: the NGSIM I-80 study section (Emeryville, CA), approximated. Lane connections: the ramp lane (merge_0) has no successor. -->
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="ramp" to="merge" fromLane="0" toLane="0"/>
    <connection from="approach" to="merge" fromLane="0" toLane="1"/>
    <connection from="approach" to="merge" fromLane="1" toLane="2"/>
    <connection from="approach" to="merge" fromLane="2" toLane="3"/>
    <connection from="approach" to="merge" fromLane="3" toLane="4"/>
    <connection from="approach" to="merge" fromLane="4" toLane="5"/>
    <connection from="approach" to="merge" fromLane="5" toLane="6"/>
    <connection from="merge" to="exit" fromLane="1" toLane="0"/>
    <connection from="merge" to="exit" fromLane="2" toLane="1"/>
    <connection from="merge" to="exit" fromLane="3" toLane="2"/>
    <connection from="merge" to="exit" fromLane="4" toLane="3"/>
    <connection from="merge" to="exit" fromLane="5" toLane="4"/>
    <connection from="merge" to="exit" fromLane="6" toLane="5"/>
</connections>
