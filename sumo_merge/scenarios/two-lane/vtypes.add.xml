<?xml version="1.0" encoding="UTF-8"?>
<!-- Vehicle types. Every vehicle is 5 m long. minGap 0: a collision is an overlap, nothing less.
     sigma 0 and speedDev 0: SUMO adds no randomness of its own; the environment commands every speed. -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <vType id="ego" length="5" minGap="0" maxSpeed="50" accel="10" decel="10" emergencyDecel="10" sigma="0" speedDev="0" color="red"/>
    <vType id="highway" length="5" minGap="0" maxSpeed="50" accel="10" decel="10" emergencyDecel="10" sigma="0" speedDev="0" color="blue"/>
</additional>
