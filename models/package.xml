<?xml version="1.0"?>
<!-- Registered by tipdrake.station with parser.package_map().AddPackageXml(...), so model
     files refer to each other as package://tipdrake_models/... -->
<package format="2">
  <name>tipdrake_models</name>
  <version>0.1.0</version>
  <description>
    IRB120 arm with a wrist F/T sensor and ball fingertip, a compliant table, and the four
    objects of the tipping experiments (box, heart, flashlight, monitor) with ground-truth
    inertials.
  </description>
  <maintainer email="tipdrake@example.org">tipdrake</maintainer>
  <license>BSD-3-Clause</license>
</package>
