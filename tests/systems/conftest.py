"""Helpers shared by the LeafSystem tests."""

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource


def add_static_obstacle(plant, name, shape, xyz, yaw=0.0):
    """A world-welded obstacle with collision and (renderable) visual geometry."""
    pose = RigidTransform(RigidTransform(xyz).rotation().MakeZRotation(yaw), xyz)
    plant.RegisterCollisionGeometry(plant.world_body(), pose, shape, name + "_collision", CoulombFriction())
    plant.RegisterVisualGeometry(plant.world_body(), pose, shape, name + "_visual", np.array([0.6, 0.6, 0.6, 1.0]))


def build_scene(builder=None, obstacles=True, renderer=False, more_obstacles=()):
    """The co-navigation plant with a wall, a bed and a pole behind the robot, and
    `more_obstacles` ((name, shape, xyz) each); all ports fed."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    from conav_drake.robot import add_patient, add_robot, exclude_robot_self_collisions

    builder = builder or DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.01, discrete_contact_approximation="sap"), builder)
    if renderer:
        # Geometry registered before a renderer exists is never rendered by it: add it first.
        from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams

        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    robot = add_robot(plant)
    patient = add_patient(plant)
    exclude_robot_self_collisions(plant, scene_graph, robot)
    if obstacles:
        add_static_obstacle(plant, "wall", Box(0.2, 6.0, 2.0), [-4.0, 0.0, 1.0])
        add_static_obstacle(plant, "bed", Box(2.0, 0.9, 0.6), [-2.2, 1.6, 0.3], yaw=0.3)
        add_static_obstacle(plant, "pole", Cylinder(0.15, 1.8), [-1.8, -1.2, 0.9])
    for name, shape, xyz in more_obstacles:
        add_static_obstacle(plant, name, shape, xyz)
    plant.Finalize()
    for instance, size in ((robot.base_instance, 6), (patient.instance, 10)):
        hold = builder.AddSystem(ConstantVectorSource(np.zeros(size)))
        builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(instance))
    return builder, plant, scene_graph, robot, patient
