<?xml version="1.0" encoding="UTF-8"?>
<!-- Nodes of the on-ramp merge. x is the distance from the road start in metres.
     radius="0" keeps netconvert from moving the lane-drop point at "ramp_end". -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start"       x="0.0"   y="0.0" type="priority" radius="0"/>
    <node id="merge_start" x="65.0"  y="0.0" type="priority" radius="0"/>
    <node id="ramp_end"    x="213.0" y="0.0" type="priority" radius="0"/>
    <node id="end"         x="263.0" y="0.0" type="priority" radius="0"/>
</nodes>
