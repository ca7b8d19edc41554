<?xml version="1.0" encoding="UTF-8"?>
<!-- long-merge: the paper's road with a 100 m longer acceleration lane. Nodes; x, y in metres. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start" x="0.00" y="0.00" type="priority" radius="0"/>
    <node id="merge_start" x="65.00" y="0.00" type="priority" radius="0"/>
    <node id="ramp_end" x="313.00" y="0.00" type="priority" radius="0"/>
    <node id="end" x="363.00" y="0.00" type="priority" radius="0"/>
</nodes>
