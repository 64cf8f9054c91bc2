<?xml version="1.0"?>
<package format="2">
  <name>srs_drake</name>
  <version>0.1.0</version>
  <description>SDF models of srs-drake: an iiwa14-like S-R-S arm, with and without an elbow offset.</description>
  <maintainer email="srs-drake@localhost">srs-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
