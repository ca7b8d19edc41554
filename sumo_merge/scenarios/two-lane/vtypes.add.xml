<?xml version="1.0" encoding="UTF-8"?>
<!-- Vehicle types of the scenario "two-lane": highway cars driven by SUMO's own Krauss
     car-following model and LC2013 lane-change model, as in "paper-sumo-drivers".
     ego: the paper's ego, commanded by the env every step (as sumo_net/vtypes.add.xml).
     highway: desired speed speedFactor x the lane's 29.16 m/s, speedFactor ~ N(0.312, 0.02)
     (about 9.1 +- 0.6 m/s, near NGSIM's 9.01 m/s, paper III-A); Krauss's own dawdling (sigma)
     and reaction (tau) as SUMO's defaults would make it, minGap 2.5 m; LC2013 at its defaults
     (strategic, cooperative, speed-gain and keep-right changes). -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <vType id="ego" length="5" minGap="0" maxSpeed="50" accel="10" decel="10" emergencyDecel="10" sigma="0" speedDev="0" color="red"/>
    <vType id="highway" length="5" minGap="2.5" maxSpeed="50" accel="2.6" decel="4.5" emergencyDecel="9" tau="1.0" sigma="0.2" speedFactor="normc(0.312,0.02,0.25,0.4)" carFollowModel="Krauss" laneChangeModel="LC2013" color="blue"/>
</additional>
