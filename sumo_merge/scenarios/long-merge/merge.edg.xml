<?xml version="1.0" encoding="UTF-8"?>
<!-- long-merge: the paper's road with a 100 m longer acceleration lane. Edges; lane 0 is SUMO's rightmost. A length attribute is the
     length along the lanes (positions along the road), whatever the drawn shape. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="approach" from="start" to="merge_start" priority="1" numLanes="2" speed="29.16">
        <lane index="0" changeLeft="emergency"/>
        <lane index="1" changeRight="emergency"/>
    </edge>
    <edge id="merge" from="merge_start" to="ramp_end" priority="1" numLanes="2" speed="29.16"/>
    <edge id="exit" from="ramp_end" to="end" priority="1" numLanes="1" speed="29.16"/>
</edges>
