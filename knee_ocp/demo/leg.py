"""A small planar leg written as an OpenSim 4 model, and a swing motion for it, generated in code.

Thigh and shank of a 75 kg, 1.75 m adult (segment masses, lengths, centres of mass and radii of
gyration from de Leva 1996, J Biomech 29:1223-1230: thigh 14.16 % of mass, 24.5 % of height, COM at
40.95 % from the hip, radius of gyration 32.9 %; shank 4.33 %, 24.6 %, 44.59 %, 25.5 %). The knee is a
translating hinge: the tibia's origin slides along the femur's axis as a spline of flexion (a few
millimetres, of the size reported by Walker et al. 1988, J Biomech 21:965-974). Three muscles
(vasti, biceps femoris short head, rectus femoris) with attachment points in the spirit of Delp 1990.

It exercises the importer (CustomJoint with SimmSpline, PinJoint, path points), inverse dynamics
and moment arms, and needs no data outside the package.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_leg_model", "write_swing_motion", "MASS", "HEIGHT"]

MASS, HEIGHT = 75.0, 1.75
THIGH = dict(mass=0.1416 * MASS, length=0.245 * HEIGHT, com=0.4095, gyration=0.329)
SHANK = dict(mass=0.0433 * MASS, length=0.246 * HEIGHT, com=0.4459, gyration=0.255)


def _inertia(seg):
    r = seg["gyration"] * seg["length"]
    i = seg["mass"] * r * r
    return f"{i:.6g} {0.2 * i:.6g} {i:.6g} 0 0 0"


def _body(name, seg):
    return f"""
      <Body name="{name}">
        <mass>{seg['mass']:.6g}</mass>
        <mass_center>0 {-seg['com'] * seg['length']:.6g} 0</mass_center>
        <inertia>{_inertia(seg)}</inertia>
      </Body>"""


def _muscle(name, f0, lopt, lts, points):
    pts = "".join(f"""
              <PathPoint name="{name}-P{i + 1}">
                <socket_parent_frame>/bodyset/{body}</socket_parent_frame>
                <location>{x:.6g} {y:.6g} 0</location>
              </PathPoint>""" for i, (body, x, y) in enumerate(points))
    return f"""
      <Thelen2003Muscle name="{name}">
        <GeometryPath name="path"><PathPointSet><objects>{pts}
        </objects></PathPointSet></GeometryPath>
        <max_isometric_force>{f0}</max_isometric_force>
        <optimal_fiber_length>{lopt}</optimal_fiber_length>
        <tendon_slack_length>{lts}</tendon_slack_length>
      </Thelen2003Muscle>"""


def write_leg_model(path) -> Path:
    """Write the leg as an OpenSim 4 ``.osim`` file (the OpenSim XML format, read back by the importer)."""
    lt, ls = THIGH["length"], SHANK["length"]
    flex = np.radians([-120, -90, -60, -30, 0, 10])
    slide = [0.004, 0.0045, 0.0035, 0.0015, 0.0, -0.0005]  # m, anterior tibial origin along femur x
    xs = " ".join(f"{v:.6g}" for v in flex)
    ys = " ".join(f"{v:.6g}" for v in slide)
    muscles = "".join([
        _muscle("vasti", 4500, 0.087, 0.20, [("femur", 0.03, -0.20), ("femur", 0.04, -0.38), ("tibia", 0.06, -0.06)]),
        _muscle("bfsh", 800, 0.173, 0.10, [("femur", -0.02, -0.22), ("femur", -0.03, -0.40), ("tibia", -0.035, -0.05)]),
        _muscle("recfem", 1170, 0.114, 0.31, [("femur", 0.03, 0.06), ("femur", 0.045, -0.39), ("tibia", 0.06, -0.06)]),
    ])
    text = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <Model name="knee_ocp_demo_leg">
    <gravity>0 -9.80665 0</gravity>
    <Ground name="ground" />
    <BodySet><objects>{_body('femur', THIGH)}{_body('tibia', SHANK)}
    </objects></BodySet>
    <JointSet><objects>
      <PinJoint name="hip">
        <socket_parent_frame>ground_offset</socket_parent_frame>
        <socket_child_frame>femur_offset</socket_child_frame>
        <coordinates><Coordinate name="hip_flexion"><range>-0.7 2.0</range></Coordinate></coordinates>
        <frames>
          <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent>
            <translation>0 {0.53 * HEIGHT:.6g} 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
          <PhysicalOffsetFrame name="femur_offset"><socket_parent>/bodyset/femur</socket_parent>
            <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
        </frames>
      </PinJoint>
      <CustomJoint name="knee">
        <socket_parent_frame>femur_offset</socket_parent_frame>
        <socket_child_frame>tibia_offset</socket_child_frame>
        <coordinates><Coordinate name="knee_angle"><range>-2.0944 0.1745</range></Coordinate></coordinates>
        <frames>
          <PhysicalOffsetFrame name="femur_offset"><socket_parent>/bodyset/femur</socket_parent>
            <translation>0 {-lt:.6g} 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
          <PhysicalOffsetFrame name="tibia_offset"><socket_parent>/bodyset/tibia</socket_parent>
            <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
        </frames>
        <SpatialTransform>
          <TransformAxis name="rotation1"><coordinates>knee_angle</coordinates><axis>0 0 1</axis>
            <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
          <TransformAxis name="rotation2"><coordinates></coordinates><axis>0 1 0</axis>
            <Constant name="function"><value>0</value></Constant></TransformAxis>
          <TransformAxis name="rotation3"><coordinates></coordinates><axis>1 0 0</axis>
            <Constant name="function"><value>0</value></Constant></TransformAxis>
          <TransformAxis name="translation1"><coordinates>knee_angle</coordinates><axis>1 0 0</axis>
            <SimmSpline name="function"><x>{xs}</x><y>{ys}</y></SimmSpline></TransformAxis>
          <TransformAxis name="translation2"><coordinates></coordinates><axis>0 1 0</axis>
            <Constant name="function"><value>0</value></Constant></TransformAxis>
          <TransformAxis name="translation3"><coordinates></coordinates><axis>0 0 1</axis>
            <Constant name="function"><value>0</value></Constant></TransformAxis>
        </SpatialTransform>
      </CustomJoint>
    </objects></JointSet>
    <ForceSet><objects>{muscles}
    </objects></ForceSet>
    <MarkerSet><objects>
      <Marker name="ankle"><socket_parent_frame>/bodyset/tibia</socket_parent_frame><location>0 {-ls:.6g} 0</location></Marker>
    </objects></MarkerSet>
  </Model>
</OpenSimDocument>
"""
    path = Path(path)
    path.write_text(text)
    return path


def write_swing_motion(path, duration=1.0, rate=100.0) -> Path:
    """A leg swing (hip 0..40 deg, knee 0..-60 deg flexion), as an OpenSim ``.mot`` in degrees."""
    from knee_ocp.io import write_sto

    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    phase = 2 * np.pi * t / duration
    hip = 20.0 - 20.0 * np.cos(phase)
    knee = -30.0 + 30.0 * np.cos(phase + 0.6)
    return write_sto(path, time=t, labels=["hip_flexion", "knee_angle"], data=np.column_stack([hip, knee]),
                     in_degrees=True, name="swing")
