<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-22T12:41:44.794683+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="merge.nod.xml"/>
        <edge-files value="merge.edg.xml"/>
        <connection-files value="merge.con.xml"/>
    </input>

    <output>
        <output-file value="/work/wt-geometry/sumo_merge/scenarios/two-lane/.merge.t57pjnbs.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <junctions>
        <no-internal-links value="true"/>
    </junctions>

    <report>
        <no-warnings value="false"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-14.40,263.00,0.00" origBoundary="0.00,-14.40,263.00,0.00" projParameter="!"/>

    <edge id="approach" from="start" to="merge_start" priority="2" length="65.00">
        <lane id="approach_0" index="0" speed="29.16" length="65.00" shape="0.00,-4.80 65.00,-4.80"/>
        <lane id="approach_1" index="1" speed="29.16" length="65.00" shape="0.00,-1.60 65.00,-1.60"/>
    </edge>
    <edge id="exit" from="ramp_end" to="end" priority="2" length="50.00">
        <lane id="exit_0" index="0" speed="29.16" length="50.00" shape="213.00,-4.80 263.00,-4.80"/>
        <lane id="exit_1" index="1" speed="29.16" length="50.00" shape="213.00,-1.60 263.00,-1.60"/>
    </edge>
    <edge id="merge" from="merge_start" to="ramp_end" priority="2" length="148.00">
        <lane id="merge_0" index="0" speed="29.16" length="148.00" acceleration="1" shape="65.00,-8.00 213.00,-8.00"/>
        <lane id="merge_1" index="1" speed="29.16" length="148.00" shape="65.00,-4.80 213.00,-4.80" changeRight="emergency"/>
        <lane id="merge_2" index="2" speed="29.16" length="148.00" shape="65.00,-1.60 213.00,-1.60"/>
    </edge>
    <edge id="ramp" from="ramp_start" to="merge_start" priority="1" length="65.00" shape="0.00,-14.40 40.00,-6.40 65.00,-6.40">
        <lane id="ramp_0" index="0" speed="29.16" length="65.00" shape="0.31,-15.97 40.16,-8.00 65.00,-8.00"/>
    </edge>

    <junction id="end" type="dead_end" x="263.00" y="0.00" incLanes="exit_0 exit_1" intLanes="" shape="263.00,-6.40 263.00,0.00" radius="0.00"/>
    <junction id="merge_start" type="priority" x="65.00" y="0.00" incLanes="approach_0 approach_1 ramp_0" intLanes="" shape="65.00,0.00 65.00,-9.60 65.00,0.00" radius="0.00">
        <request index="0" response="000" foes="000"/>
        <request index="1" response="000" foes="000"/>
        <request index="2" response="000" foes="000"/>
    </junction>
    <junction id="ramp_end" type="priority" x="213.00" y="0.00" incLanes="merge_0 merge_1 merge_2" intLanes="" shape="213.00,0.00 213.00,-9.60 213.00,0.00" radius="0.00">
        <request index="0" response="00" foes="00"/>
        <request index="1" response="00" foes="00"/>
    </junction>
    <junction id="ramp_start" type="dead_end" x="0.00" y="-14.40" incLanes="" intLanes="" shape="-0.00,-14.40 0.63,-17.54" radius="0.00"/>
    <junction id="start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-6.40" radius="0.00"/>

    <connection from="approach" to="merge" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="1" toLane="0" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="2" toLane="1" dir="s" state="M"/>
    <connection from="ramp" to="merge" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
