"""PlanarLidar: analytic ranges, faults of the scene, and a cross-check against a rendered depth camera."""

import math

import numpy as np
import pytest
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    RenderCameraCore,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from conav_drake import platform
from conav_drake.perception.lidar import LidarModel
from conav_drake.perception.raycast import cast_rays
from conav_drake.robot import set_default_start_state
from conav_drake.systems.planar_lidar import PlanarLidar
from conav_drake.systems.scene_slice import SceneSlicer, collision_geometries_of

from .conftest import build_scene


def make_lidar_diagram(noisy=False, camera=False):
    builder, plant, scene_graph, robot, patient = build_scene(renderer=camera)
    lidar = builder.AddSystem(
        PlanarLidar(plant, scene_graph.model_inspector(), robot.rear_lidar_frame, noisy=noisy, excluded_bodies=robot.bodies)
    )
    lidar.set_name("rear_lidar")
    builder.Connect(scene_graph.get_query_output_port(), lidar.get_input_port(0))
    builder.Connect(plant.get_body_poses_output_port(), lidar.get_input_port(1))
    sensor = None
    if camera:
        width, height, fov_x = 801, 3, math.radians(100)
        focal = (width / 2) / math.tan(fov_x / 2)
        fov_y = 2 * math.atan((height / 2) / focal)
        core = RenderCameraCore("vtk", CameraInfo(width, height, fov_y), ClippingRange(0.01, 30.0), RigidTransform())
        # Camera axes in {L}: z along the centre beam (x_L), x to the right (-y_L), y down (-z_L).
        # The robot stands still at the origin in these tests, so the camera is placed in the world
        # at the rear lidar's pose there.
        R_LC = RotationMatrix(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
        X_WL = RigidTransform(RotationMatrix.MakeZRotation(platform.REAR_LIDAR_XY_YAW[2]),
                              [*platform.REAR_LIDAR_XY_YAW[:2], platform.LIDAR_HEIGHT_M])
        sensor = builder.AddSystem(
            RgbdSensor(scene_graph.world_frame_id(), X_WL @ RigidTransform(R_LC, [0, 0, 0]),
                       DepthRenderCamera(core, DepthRange(0.02, 25.0)))
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_default_start_state(plant, plant_context, robot, patient)
    return diagram, context, plant, scene_graph, robot, patient, lidar, sensor


def scan_once(diagram, context, lidar):
    lidar_context = lidar.GetMyMutableContextFromRoot(context)
    lidar.ExecuteForcedEvents(lidar_context)
    return lidar.get_output_port(0).Eval(lidar_context)


def test_rear_lidar_sees_the_patients_legs_at_calf_height():
    diagram, context, plant, _, robot, patient, lidar, _ = make_lidar_diagram()
    ranges = scan_once(diagram, context, lidar)
    assert ranges.shape == (platform.LIDAR_NUM_BEAMS,)
    pose = lidar.get_output_port(1).Eval(lidar.GetMyContextFromRoot(context))
    np.testing.assert_allclose(pose[:2], platform.REAR_LIDAR_XY_YAW[:2], atol=1e-9)
    assert abs(abs(pose[2]) - math.pi) < 1e-9
    # Legs at (-0.99, +-0.10) in the world; the lidar at (-0.393, 0) looks along -x.
    for side in (1.0, -1.0):
        leg = np.array([-0.99, side * 0.10])
        offset = leg - np.array(platform.REAR_LIDAR_XY_YAW[:2])
        bearing = math.atan2(offset[1], offset[0]) - math.pi  # in {L}
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        beam = int(np.argmin(np.abs(lidar.angles - bearing)))
        expected = np.linalg.norm(offset) - platform.PATIENT_LEG_RADIUS_M
        assert ranges[beam] == pytest.approx(expected, abs=0.01)
    # Straight back, between the legs, the beam reaches the wall at x = -3.9.
    centre = int(np.argmin(np.abs(lidar.angles)))
    assert ranges[centre] == pytest.approx(3.9 - 0.393, abs=1e-6)


def test_front_lidar_scans_forward_from_its_urdf_mount():
    from pydrake.geometry import Box, Cylinder

    # A wall 3 m ahead of the base and a post off to the left, in front of the robot only.
    front = [("front_wall", Box(0.2, 6.0, 2.0), [3.1, 0.0, 1.0]), ("post", Cylinder(0.1, 1.8), [1.5, 1.0, 0.9])]
    builder, plant, scene_graph, robot, patient = build_scene(more_obstacles=front)
    lidar = builder.AddSystem(PlanarLidar(plant, scene_graph.model_inspector(), robot.front_lidar_frame,
                                          noisy=False, excluded_bodies=robot.bodies))
    builder.Connect(scene_graph.get_query_output_port(), lidar.get_input_port(0))
    builder.Connect(plant.get_body_poses_output_port(), lidar.get_input_port(1))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_default_start_state(plant, plant.GetMyMutableContextFromRoot(context), robot, patient)
    ranges = scan_once(diagram, context, lidar)
    pose = lidar.get_output_port(1).Eval(lidar.GetMyContextFromRoot(context))
    np.testing.assert_allclose(pose, platform.FRONT_LIDAR_XY_YAW, atol=1e-9)
    mount = np.array(platform.FRONT_LIDAR_XY_YAW[:2])
    centre = int(np.argmin(np.abs(lidar.angles)))
    assert ranges[centre] == pytest.approx(3.0 - mount[0], abs=1e-6)  # the wall's face at x = 3.0
    offset = np.array([1.5, 1.0]) - mount
    beam = int(np.argmin(np.abs(lidar.angles - math.atan2(offset[1], offset[0]))))
    assert ranges[beam] == pytest.approx(np.linalg.norm(offset) - 0.1, abs=0.01)  # the post, to its left
    # Nothing of the rear scene (the patient, the bed, the wall behind) reaches the front scan.
    assert ranges.min() > 1.0


def test_noise_is_seeded_and_held_between_scans():
    diagram, context, *_, lidar, _ = make_lidar_diagram(noisy=True)
    first = scan_once(diagram, context, lidar).copy()
    again = make_lidar_diagram(noisy=True)
    np.testing.assert_array_equal(first, scan_once(again[0], again[1], again[6]))
    clean = make_lidar_diagram(noisy=False)
    difference = first - scan_once(clean[0], clean[1], clean[6])
    assert 0.005 < np.std(difference[np.abs(difference) < 0.1]) < 0.03  # ~1.5 cm range noise


def test_matches_a_rendered_depth_camera_within_1cm():
    diagram, context, plant, scene_graph, robot, patient, lidar, sensor = make_lidar_diagram(camera=True)
    # Swing the legs as in mid-stride: the slice must still match the rendered geometry.
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for joint, angle in zip(patient.hip_joints, (0.25, -0.25)):
        joint.set_angle(plant_context, angle)
    depth = sensor.depth_image_32F_output_port().Eval(sensor.GetMyContextFromRoot(context)).data[1, :, 0]
    width = depth.shape[0]
    focal = (width / 2) / math.tan(math.radians(100) / 2)
    x_image = (np.arange(width) + 0.5 - width / 2) / focal
    camera_ranges = depth * np.sqrt(1 + x_image**2)
    angles = -np.arctan(x_image)  # image right is the lidar's -y
    # Our slicer + ray caster at exactly the pixels' bearings.
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    slicer = SceneSlicer(scene_graph.model_inspector(), collision_geometries_of(plant, robot.bodies))
    section = slicer.slice(query, platform.LIDAR_HEIGHT_M)
    origin = np.array(platform.REAR_LIDAR_XY_YAW[:2])
    ours = cast_rays(origin[None], np.array([math.pi]), angles, circles=section.circles[None],
                     segments=section.segments[None], max_range=25.0)[0]
    valid = np.isfinite(camera_ranges) & (camera_ranges < 24.0)
    # Beams that graze an edge differ by a pixel's footprint; compare away from depth edges.
    smooth = np.abs(np.gradient(np.where(valid, camera_ranges, 100.0))) < 0.05
    mask = valid & smooth
    assert mask.sum() > 0.8 * width
    error = np.abs(ours[mask] - camera_ranges[mask])
    assert error.max() < 0.01, error.max()
    assert np.median(error) < 0.002
    # The legs were in view (some beams well short of the wall and the bed).
    assert np.sum(camera_ranges[valid] < 0.8) > 10

    # The system itself: PlanarLidar's output port (noise off) against the camera, interpolated
    # at the lidar's own beam bearings where both neighbouring pixels are away from depth edges.
    scan = scan_once(diagram, context, lidar)
    order = np.argsort(angles)
    in_view = np.abs(lidar.angles) < angles.max()
    beams = lidar.angles[in_view]
    camera_at_beams = np.interp(beams, angles[order], np.where(mask, camera_ranges, np.nan)[order])
    compared = np.isfinite(camera_at_beams)
    assert compared.sum() > 0.8 * in_view.sum()
    port_error = np.abs(scan[in_view][compared] - camera_at_beams[compared])
    assert port_error.max() < 0.01, port_error.max()
    assert np.sum(scan[in_view][compared] < 0.8) > 5  # legs among the compared beams


def test_unsupported_shape_is_a_clear_error():
    from pydrake.geometry import Ellipsoid
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from .conftest import add_static_obstacle

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.01), builder)
    add_static_obstacle(plant, "egg", Ellipsoid(0.2, 0.3, 0.4), [1.0, 0.0, 0.3])
    plant.Finalize()
    with pytest.raises(ValueError, match="egg.*Cylinder, Capsule, Sphere, Box.*not Ellipsoid"):
        SceneSlicer(scene_graph.model_inspector())


def test_bad_period():
    builder, plant, scene_graph, robot, _ = build_scene(obstacles=False)
    with pytest.raises(ValueError, match="period_s"):
        PlanarLidar(plant, scene_graph.model_inspector(), robot.rear_lidar_frame, period_s=0.0)
    assert isinstance(LidarModel().angles, np.ndarray)
