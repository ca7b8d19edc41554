<?xml version="1.0" encoding="UTF-8"?>
<!-- i80: the NGSIM I-80 study section (Emeryville, CA), approximated. Nodes; x, y in metres. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start" x="0.00" y="0.00" type="priority" radius="0"/>
    <node id="ramp_start" x="0.00" y="-27.20" type="priority" radius="0"/>
    <node id="merge_start" x="65.00" y="0.00" type="priority" radius="0"/>
    <node id="ramp_end" x="213.00" y="0.00" type="priority" radius="0"/>
    <node id="end" x="503.00" y="0.00" type="priority" radius="0"/>
</nodes>
