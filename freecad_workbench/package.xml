<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>BladeCAM</name>
  <description>Adaptive repair CAM for aero-engine blades: reconstruct the deformed blade from its nominal model and a scan, transfer and clip toolpaths to the weld deposit, simulate, and export G-code through FreeCAD's Path post-processors. Front end of the blade_cam engine.</description>
  <version>0.1.0</version>
  <date>2026-12-12</date>
  <maintainer email="blade-cam@example.org">blade_cam developers</maintainer>
  <license file="LICENSE">MIT</license>
  <url type="repository" branch="main">https://github.com/blade-cam/blade_cam</url>
  <url type="readme">https://github.com/blade-cam/blade_cam/blob/main/freecad_workbench/README.md</url>
  <icon>Resources/icons/BladeCAM.svg</icon>
  <freecadmin>0.20</freecadmin>
  <depend type="internal">Mesh</depend>
  <depend type="internal">Points</depend>
  <tag>CAM</tag>
  <tag>Path</tag>
  <tag>CAM workbench</tag>
  <tag>repair</tag>
  <tag>turbine blade</tag>
  <tag>mesh</tag>
  <content>
    <!-- One workbench entry (FreeCAD 1.0 skips a Mod any of whose entries has a freecadmax
         below it). FreeCAD 1.0 renamed the Path workbench to CAM (its Python module is still
         Path): both names are optional dependencies, so each Addon Manager finds the one it
         knows and does not miss the other. -->
    <workbench>
      <name>BladeCAM</name>
      <classname>BladeCAMWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>Resources/icons/BladeCAM.svg</icon>
      <freecadmin>0.20</freecadmin>
      <depend optional="true">Path</depend>
      <depend optional="true">CAM</depend>
      <depend>Mesh</depend>
      <depend>Points</depend>
    </workbench>
    <!-- Python packages of the blade_cam engine. They are needed in FreeCAD's own Python
         only for the in-process engine; the default engine is a separate environment
         (Preferences > BladeCAM). FreeCAD 0.21+ reads type="python"; 0.20 reads
         metadata.txt (this entry is skipped there by its freecadmin). -->
    <other>
      <name>blade_cam engine dependencies</name>
      <freecadmin>0.21</freecadmin>
      <depend type="python">numpy</depend>
      <depend type="python" optional="true">scipy</depend>
      <depend type="python" optional="true">trimesh</depend>
      <depend type="python" optional="true">pymeshlab</depend>
      <depend type="python" optional="true">cadquery</depend>
    </other>
  </content>
</package>
