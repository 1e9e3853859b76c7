<?xml version="1.0"?>
<package format="3">
  <name>sixwheel_description</name>
  <version>0.0.1</version>
  <description>test rover for rover_sim</description>
  <maintainer email="none@example.org">rover_sim</maintainer>
  <license>BSD-3-Clause</license>
</package>
