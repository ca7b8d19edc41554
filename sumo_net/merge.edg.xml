<?xml version="1.0" encoding="UTF-8"?>
<!-- Edges of the on-ramp merge. Lane 0 (SUMO's rightmost) is the on-ramp, lane 1 the highway.
     "approach": before the legal merge zone, lane changes blocked for all but emergency vehicles.
     "merge":    the legal merge zone, from merge_start to ramp_end; the ramp lane dead-ends here.
     "exit":     the single highway lane after the ramp has ended. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="approach" from="start" to="merge_start" priority="1" numLanes="2" speed="29.16">
        <lane index="0" changeLeft="emergency"/>
        <lane index="1" changeRight="emergency"/>
    </edge>
    <edge id="merge" from="merge_start" to="ramp_end" priority="1" numLanes="2" speed="29.16"/>
    <edge id="exit" from="ramp_end" to="end" priority="1" numLanes="1" speed="29.16"/>
</edges>
