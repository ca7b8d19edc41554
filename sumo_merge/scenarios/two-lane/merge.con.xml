<?xml version="1.0" encoding="UTF-8"?>
<!-- two-lane: a two-lane highway, the on-ramp its own edge feeding an acceleration lane. Lane connections: the ramp lane (merge_0) has no successor. -->
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="ramp" to="merge" fromLane="0" toLane="0"/>
    <connection from="approach" to="merge" fromLane="0" toLane="1"/>
    <connection from="approach" to="merge" fromLane="1" toLane="2"/>
    <connection from="merge" to="exit" fromLane="1" toLane="0"/>
    <connection from="merge" to="exit" fromLane="2" toLane="1"/>
</connections>
