<?xml version="1.0" encoding="UTF-8"?>
<!-- Vehicle types of the scenario profile "paper-flows": the paper's road, highway cars from SUMO
     flows (flows.rou.xml), driven by SUMO's own Krauss car-following model and LC2013 lane-change
     model.
     ego: the paper's ego, commanded by the env every step (as sumo_net/vtypes.add.xml).
     highway: as paper-sumo-drivers' (sigma 0.2, tau 1 s, minGap 2.5 m), but a desired speed of
     speedFactor ~ N(0.33, 0.02) x the lane's 29.16 m/s (about 9.6 +- 0.6 m/s): these cars enter
     at their desired speed (departSpeed "desired"), and Krauss's dawdling and the braking behind
     the merged ego bring the mean speed on the road to about NGSIM's 9.01 m/s (paper III-A). -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <vType id="ego" length="5" minGap="0" maxSpeed="50" accel="10" decel="10" emergencyDecel="10" sigma="0" speedDev="0" color="red"/>
    <vType id="highway" length="5" minGap="2.5" maxSpeed="50" accel="2.6" decel="4.5" emergencyDecel="9" tau="1.0" sigma="0.2" speedFactor="normc(0.33,0.02,0.25,0.4)" carFollowModel="Krauss" laneChangeModel="LC2013" color="blue"/>
</additional>
