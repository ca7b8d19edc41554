<?xml version="1.0" encoding="UTF-8"?>
<!-- i80: the NGSIM I-80 study section (Emeryville, CA), approximated. Edges; lane 0 is SUMO's rightmost. A length attribute is the
     length along the lanes (positions along the road), whatever the drawn shape. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="approach" from="start" to="merge_start" priority="2" numLanes="6" speed="29.16" length="65"/>
    <edge id="ramp" from="ramp_start" to="merge_start" priority="1" numLanes="1" speed="29.16" length="65" shape="0.00,-27.20 40.00,-19.20 65.00,-19.20"/>
    <edge id="merge" from="merge_start" to="ramp_end" priority="2" numLanes="7" speed="29.16" length="148">
        <lane index="1" changeRight="emergency"/>
    </edge>
    <edge id="exit" from="ramp_end" to="end" priority="2" numLanes="6" speed="29.16" length="290"/>
</edges>
