<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-22T12:41:44.499172+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="merge.nod.xml"/>
        <edge-files value="merge.edg.xml"/>
        <connection-files value="merge.con.xml"/>
    </input>

    <output>
        <output-file value="/work/wt-geometry/sumo_merge/scenarios/i80/.merge.juyrnboc.net.xml"/>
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

    <location netOffset="0.00,0.00" convBoundary="0.00,-27.20,503.00,0.00" origBoundary="0.00,-27.20,503.00,0.00" projParameter="!"/>

    <edge id="approach" from="start" to="merge_start" priority="2" length="65.00">
        <lane id="approach_0" index="0" speed="29.16" length="65.00" shape="0.00,-17.60 65.00,-17.60"/>
        <lane id="approach_1" index="1" speed="29.16" length="65.00" shape="0.00,-14.40 65.00,-14.40"/>
        <lane id="approach_2" index="2" speed="29.16" length="65.00" shape="0.00,-11.20 65.00,-11.20"/>
        <lane id="approach_3" index="3" speed="29.16" length="65.00" shape="0.00,-8.00 65.00,-8.00"/>
        <lane id="approach_4" index="4" speed="29.16" length="65.00" shape="0.00,-4.80 65.00,-4.80"/>
        <lane id="approach_5" index="5" speed="29.16" length="65.00" shape="0.00,-1.60 65.00,-1.60"/>
    </edge>
    <edge id="exit" from="ramp_end" to="end" priority="2" length="290.00">
        <lane id="exit_0" index="0" speed="29.16" length="290.00" shape="213.00,-17.60 503.00,-17.60"/>
        <lane id="exit_1" index="1" speed="29.16" length="290.00" shape="213.00,-14.40 503.00,-14.40"/>
        <lane id="exit_2" index="2" speed="29.16" length="290.00" shape="213.00,-11.20 503.00,-11.20"/>
        <lane id="exit_3" index="3" speed="29.16" length="290.00" shape="213.00,-8.00 503.00,-8.00"/>
        <lane id="exit_4" index="4" speed="29.16" length="290.00" shape="213.00,-4.80 503.00,-4.80"/>
        <lane id="exit_5" index="5" speed="29.16" length="290.00" shape="213.00,-1.60 503.00,-1.60"/>
    </edge>
    <edge id="merge" from="merge_start" to="ramp_end" priority="2" length="148.00">
        <lane id="merge_0" index="0" speed="29.16" length="148.00" acceleration="1" shape="65.00,-20.80 213.00,-20.80"/>
        <lane id="merge_1" index="1" speed="29.16" length="148.00" shape="65.00,-17.60 213.00,-17.60" changeRight="emergency"/>
        <lane id="merge_2" index="2" speed="29.16" length="148.00" shape="65.00,-14.40 213.00,-14.40"/>
        <lane id="merge_3" index="3" speed="29.16" length="148.00" shape="65.00,-11.20 213.00,-11.20"/>
        <lane id="merge_4" index="4" speed="29.16" length="148.00" shape="65.00,-8.00 213.00,-8.00"/>
        <lane id="merge_5" index="5" speed="29.16" length="148.00" shape="65.00,-4.80 213.00,-4.80"/>
        <lane id="merge_6" index="6" speed="29.16" length="148.00" shape="65.00,-1.60 213.00,-1.60"/>
    </edge>
    <edge id="ramp" from="ramp_start" to="merge_start" priority="1" length="65.00" shape="0.00,-27.20 40.00,-19.20 65.00,-19.20">
        <lane id="ramp_0" index="0" speed="29.16" length="65.00" shape="0.31,-28.77 40.16,-20.80 65.00,-20.80"/>
    </edge>

    <junction id="end" type="dead_end" x="503.00" y="0.00" incLanes="exit_0 exit_1 exit_2 exit_3 exit_4 exit_5" intLanes="" shape="503.00,-19.20 503.00,0.00" radius="0.00"/>
    <junction id="merge_start" type="priority" x="65.00" y="0.00" incLanes="approach_0 approach_1 approach_2 approach_3 approach_4 approach_5 ramp_0" intLanes="" shape="65.00,0.00 65.00,-22.40 65.00,0.00" radius="0.00">
        <request index="0" response="0000000" foes="0000000"/>
        <request index="1" response="0000000" foes="0000000"/>
        <request index="2" response="0000000" foes="0000000"/>
        <request index="3" response="0000000" foes="0000000"/>
        <request index="4" response="0000000" foes="0000000"/>
        <request index="5" response="0000000" foes="0000000"/>
        <request index="6" response="0000000" foes="0000000"/>
    </junction>
    <junction id="ramp_end" type="priority" x="213.00" y="0.00" incLanes="merge_0 merge_1 merge_2 merge_3 merge_4 merge_5 merge_6" intLanes="" shape="213.00,0.00 213.00,-22.40 213.00,0.00" radius="0.00">
        <request index="0" response="000000" foes="000000"/>
        <request index="1" response="000000" foes="000000"/>
        <request index="2" response="000000" foes="000000"/>
        <request index="3" response="000000" foes="000000"/>
        <request index="4" response="000000" foes="000000"/>
        <request index="5" response="000000" foes="000000"/>
    </junction>
    <junction id="ramp_start" type="dead_end" x="0.00" y="-27.20" incLanes="" intLanes="" shape="-0.00,-27.20 0.63,-30.34" radius="0.00"/>
    <junction id="start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-19.20" radius="0.00"/>

    <connection from="approach" to="merge" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="3" toLane="4" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="4" toLane="5" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="5" toLane="6" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="1" toLane="0" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="2" toLane="1" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="3" toLane="2" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="4" toLane="3" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="5" toLane="4" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="6" toLane="5" dir="s" state="M"/>
    <connection from="ramp" to="merge" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
