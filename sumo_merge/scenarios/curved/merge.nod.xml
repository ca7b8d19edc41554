<?xml version="1.0" encoding="UTF-8"?>
<!-- curved: the paper's road along a left-hand arc of radius 500 m. Nodes; x, y in metres. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start" x="0.00" y="0.00" type="priority" radius="0"/>
    <node id="merge_start" x="64.82" y="4.22" type="priority" radius="0"/>
    <node id="ramp_end" x="206.62" y="44.69" type="priority" radius="0"/>
    <node id="end" x="251.04" y="67.59" type="priority" radius="0"/>
</nodes>
