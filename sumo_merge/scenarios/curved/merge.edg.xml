<?xml version="1.0" encoding="UTF-8"?>
<!-- curved: the paper's road along a left-hand arc of radius 500 m. Edges; lane 0 is SUMO's rightmost. A length attribute is the
     length along the lanes (positions along the road), whatever the drawn shape. -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="approach" from="start" to="merge_start" priority="1" numLanes="2" speed="29.16" length="65" shape="0.00,0.00 5.00,0.02 10.00,0.10 15.00,0.22 19.99,0.40 24.99,0.62 29.98,0.90 34.97,1.22 39.96,1.60 44.94,2.02 49.92,2.50 54.89,3.02 59.86,3.60 64.82,4.22">
        <lane index="0" changeLeft="emergency"/>
        <lane index="1" changeRight="emergency"/>
    </edge>
    <edge id="merge" from="merge_start" to="ramp_end" priority="1" numLanes="2" speed="29.16" length="148" shape="64.82,4.22 69.71,4.88 74.59,5.59 79.46,6.35 84.33,7.16 89.19,8.02 94.04,8.92 98.88,9.87 103.71,10.87 108.53,11.92 113.34,13.02 118.14,14.16 122.93,15.35 127.70,16.58 132.47,17.87 137.22,19.20 141.95,20.57 146.68,22.00 151.39,23.47 156.08,24.99 160.76,26.55 165.42,28.16 170.07,29.81 174.70,31.51 179.32,33.26 183.91,35.05 188.49,36.89 193.05,38.77 197.59,40.70 202.11,42.67 206.62,44.69"/>
    <edge id="exit" from="ramp_end" to="end" priority="1" numLanes="1" speed="29.16" length="50" shape="206.62,44.69 211.16,46.78 215.68,48.91 220.18,51.09 224.66,53.31 229.11,55.58 233.55,57.90 237.96,60.25 242.34,62.65 246.70,65.10 251.04,67.59"/>
</edges>
