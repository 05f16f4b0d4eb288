<?xml version="1.0"?>
<package format="2">
  <name>octomap_msgs</name>
  <version>0.0.0</version>
  <description>Vendored message definitions of octomap_msgs (standard ROS 1 text, see ../README.md).</description>
  <maintainer email="fleet@example.invalid">shelf-fleet</maintainer>
  <license>BSD</license>
</package>
