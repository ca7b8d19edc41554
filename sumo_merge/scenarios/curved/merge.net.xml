<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-22T12:41:44.348692+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="merge.nod.xml"/>
        <edge-files value="merge.edg.xml"/>
        <connection-files value="merge.con.xml"/>
    </input>

    <output>
        <output-file value="/work/wt-geometry/sumo_merge/scenarios/curved/.merge.70g_cdgs.net.xml"/>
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

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,251.04,67.59" origBoundary="0.00,0.00,251.04,67.59" projParameter="!"/>

    <edge id="approach" from="start" to="merge_start" priority="1" length="65.00" shape="0.00,0.00 5.00,0.02 10.00,0.10 15.00,0.22 19.99,0.40 24.99,0.62 29.98,0.90 34.97,1.22 39.96,1.60 44.94,2.02 49.92,2.50 54.89,3.02 59.86,3.60 64.82,4.22">
        <lane id="approach_0" index="0" speed="29.16" length="65.00" shape="0.02,-4.80 5.05,-4.78 10.10,-4.70 15.14,-4.58 20.18,-4.40 25.23,-4.17 30.27,-3.89 35.31,-3.57 40.34,-3.18 45.37,-2.76 50.40,-2.28 55.42,-1.75 60.44,-1.17 65.28,-0.56" changeLeft="emergency"/>
        <lane id="approach_1" index="1" speed="29.16" length="65.00" shape="0.01,-1.60 5.02,-1.58 10.03,-1.50 15.05,-1.38 20.05,-1.20 25.07,-0.98 30.08,-0.70 35.08,-0.38 40.09,0.01 45.08,0.43 50.08,0.91 55.07,1.43 60.05,2.01 64.89,2.62" changeRight="emergency"/>
    </edge>
    <edge id="exit" from="ramp_end" to="end" priority="1" length="50.00" shape="206.62,44.69 211.16,46.78 215.68,48.91 220.18,51.09 224.66,53.31 229.11,55.58 233.55,57.90 237.96,60.25 242.34,62.65 246.70,65.10 251.04,67.59">
        <lane id="exit_0" index="0" speed="29.16" length="50.00" shape="207.27,43.23 211.84,45.33 216.37,47.47 220.88,49.65 225.38,51.88 229.84,54.16 234.30,56.48 238.72,58.84 243.12,61.25 247.49,63.71 251.84,66.20"/>
    </edge>
    <edge id="merge" from="merge_start" to="ramp_end" priority="1" length="148.00" shape="64.82,4.22 69.71,4.88 74.59,5.59 79.46,6.35 84.33,7.16 89.19,8.02 94.04,8.92 98.88,9.87 103.71,10.87 108.53,11.92 113.34,13.02 118.14,14.16 122.93,15.35 127.70,16.58 132.47,17.87 137.22,19.20 141.95,20.57 146.68,22.00 151.39,23.47 156.08,24.99 160.76,26.55 165.42,28.16 170.07,29.81 174.70,31.51 179.32,33.26 183.91,35.05 188.49,36.89 193.05,38.77 197.59,40.70 202.11,42.67 206.62,44.69">
        <lane id="merge_0" index="0" speed="29.16" length="148.00" shape="65.59,-0.52 70.38,0.13 75.31,0.84 80.22,1.61 85.14,2.43 90.05,3.30 94.94,4.21 99.83,5.16 104.71,6.17 109.58,7.24 114.43,8.35 119.27,9.50 124.11,10.70 128.93,11.94 133.74,13.24 138.53,14.58 143.31,15.97 148.09,17.41 152.84,18.90 157.58,20.43 162.30,22.00 167.01,23.63 171.70,25.30 176.38,27.01 181.04,28.78 185.68,30.59 190.30,32.44 194.90,34.34 199.49,36.29 204.05,38.28 208.59,40.31"/>
        <lane id="merge_1" index="1" speed="29.16" length="148.00" shape="65.16,2.65 69.93,3.30 74.83,4.01 79.71,4.77 84.60,5.58 89.48,6.45 94.34,7.35 99.20,8.30 104.04,9.30 108.88,10.36 113.70,11.46 118.52,12.61 123.32,13.80 128.11,15.03 132.89,16.33 137.66,17.66 142.40,19.04 147.15,20.47 151.87,21.95 156.58,23.47 161.27,25.03 165.95,26.65 170.61,28.31 175.26,30.01 179.89,31.77 184.50,33.56 189.09,35.41 193.67,37.29 198.22,39.23 202.76,41.21 207.28,43.23"/>
    </edge>

    <junction id="end" type="dead_end" x="251.04" y="67.59" incLanes="exit_0" intLanes="" shape="252.63,64.81 251.04,67.59" radius="0.00"/>
    <junction id="merge_start" type="priority" x="64.82" y="4.22" incLanes="approach_0 approach_1" intLanes="" shape="64.95,4.24 65.81,-2.10 65.48,-2.15 64.69,4.20" radius="0.00">
        <request index="0" response="00" foes="00"/>
        <request index="1" response="00" foes="00"/>
    </junction>
    <junction id="ramp_end" type="priority" x="206.62" y="44.69" incLanes="merge_0 merge_1" intLanes="" shape="206.60,44.68 207.94,41.78 209.25,38.85 206.63,44.69" radius="0.00">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,-0.00 0.03,-6.40" radius="0.00"/>

    <connection from="approach" to="merge" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="approach" to="merge" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from="merge" to="exit" fromLane="1" toLane="0" dir="s" state="M"/>

</net>
