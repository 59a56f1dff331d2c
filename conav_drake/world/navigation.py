"""A global planner for the static map: geodesic distance to the goal on a grid, per episode.

ORCA is a local method: heading straight for a goal behind a concave obstacle (a U of furniture,
a dead-end bay) it stops in front of it. `NavigationField` gives the direction along the
shortest path around the static obstacles instead, for the privileged teacher and any other
scripted policy; `passable` tells whether such a path exists at all (the corridor layouts that
have none are redrawn, conav_drake.world.scenarios). One grid per episode over the bounding box of all obstacles (so every episode's
grid has the same shape and queries are batched); a cell is free when its centre is at least
`clearance_m` from every obstacle surface; Dijkstra over the 8-connected free cells from the goal
gives each cell its path cost, where a step costs its length times (1 + `clearance_cost` x the
metres by which the cells fall short of `preferred_clearance_m`), so paths keep well clear where
there is room and squeeze through the tight spots the corridor has (two beds on opposite walls
leave slaloms barely wider than the robot); a query descends that field `lookahead_cells` steps
and returns the unit direction to where it got. Points in blocked or unreachable cells head for the nearest
reachable cell. Plain numpy/scipy, no pydrake.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from conav_drake.config import check_positive
from conav_drake.world.geometry import Polygons, inside_polygons

_NEIGHBOURS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])


class NavigationField:
    """Shortest-path directions to each episode's goal around its static obstacles."""

    def __init__(
        self,
        polygons: Polygons,
        clearance_m: float,
        preferred_clearance_m: float | None = None,
        clearance_cost: float = 10.0,
        resolution_m: float = 0.1,
        lookahead_cells: int = 10,
    ):
        check_positive("resolution_m", resolution_m)
        check_positive("clearance_m", clearance_m)
        if clearance_cost < 0:
            raise ValueError(f"clearance_cost: must be >= 0, got {clearance_cost}")
        if not isinstance(lookahead_cells, int) or lookahead_cells < 1:
            raise ValueError(f"lookahead_cells: must be a positive integer, got {lookahead_cells!r}")
        self.clearance_m, self.resolution_m, self.lookahead_cells = clearance_m, resolution_m, lookahead_cells
        self.preferred_clearance_m = clearance_m if preferred_clearance_m is None else preferred_clearance_m
        self.clearance_cost = clearance_cost
        used = np.arange(polygons.vertices.shape[2])[None, None, :] < polygons.vertex_count[..., None]
        points = polygons.vertices[used]
        if len(points) == 0:
            raise ValueError("NavigationField needs static obstacles (the scenario has none)")
        self.origin = points.min(axis=0) - resolution_m
        self.shape = tuple(int(s) for s in np.ceil((points.max(axis=0) + resolution_m - self.origin) / resolution_m))
        ix, iy = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        self.centres = self.origin + (np.stack([ix, iy], axis=-1).reshape(-1, 2) + 0.5) * resolution_m
        b, cells = polygons.batch, self.centres.shape[0]
        self.goals = np.full((b, 2), np.nan)
        self.vertices = np.full_like(polygons.vertices, np.nan)
        self.next_cell = np.tile(np.arange(cells), (b, 1))  # steepest descent, a fixed point at the goal
        self.goal_cell = np.zeros(b, dtype=int)
        self.reachable = np.zeros((b, cells), dtype=bool)

    def update(self, goals: np.ndarray, polygons: Polygons) -> None:
        """Re-plans the episodes whose goal or obstacles changed since the last call."""
        changed = np.any(self.goals != goals, axis=-1)
        changed |= np.any(self.vertices != polygons.vertices, axis=(1, 2, 3))
        for row in np.flatnonzero(changed):
            self._plan(row, goals[row], self.clearance(polygons.vertices[row], polygons.vertex_count[row]))
            self.goals[row] = goals[row]
            self.vertices[row] = polygons.vertices[row]

    def clearance(self, vertices: np.ndarray, vertex_count: np.ndarray) -> np.ndarray:
        """(cells,) a lower bound on each cell centre's distance to one episode's obstacles.

        The obstacles are rasterised (their edges sampled at half a cell, their interiors filled
        within their bounding boxes) and the distance transform gives each free cell the distance
        to the nearest occupied cell centre; half a cell diagonal less is below the true distance
        and within one diagonal of it (checked against the exact distance in the tests).
        """
        nx, ny = self.shape
        occupied = np.zeros(nx * ny, dtype=bool)
        for polygon, count in zip(vertices, vertex_count):
            if count < 2:
                continue
            corners = polygon[:count]
            ends = np.roll(corners, -1, axis=0)
            samples = max(2, int(np.ceil(np.max(np.linalg.norm(ends - corners, axis=-1)) / (0.5 * self.resolution_m))) + 1)
            t = np.linspace(0.0, 1.0, samples)[None, :, None]
            occupied[self.cell_of((corners[:, None] + t * (ends - corners)[:, None]).reshape(-1, 2))] = True
            if count >= 3:
                low, high = self.cell_of(corners.min(axis=0)[None])[0], self.cell_of(corners.max(axis=0)[None])[0]
                xs, ys = np.arange(low // ny, high // ny + 1), np.arange(low % ny, high % ny + 1)
                box = (xs[:, None] * ny + ys[None, :]).reshape(-1)
                single = Polygons(polygon[None, None], np.array([[count]]))
                occupied[box[inside_polygons(self.centres[box][None], single)[0]]] = True
        if not occupied.any():
            return np.full(nx * ny, np.inf)
        cells = ndimage.distance_transform_edt(~occupied.reshape(nx, ny)).reshape(-1)
        return np.maximum(0.0, (cells - 0.5 * np.sqrt(2.0)) * self.resolution_m)

    def _plan(self, row: int, goal: np.ndarray, clearance: np.ndarray) -> None:
        nx, ny = self.shape
        free = clearance >= self.clearance_m
        grid = free.reshape(nx, ny)
        if not grid.any():
            raise ValueError(f"NavigationField: no free cell with clearance_m={self.clearance_m} in episode row {row}")
        # The goal's cell, or the free cell nearest to it when the goal itself is too close to a wall.
        free_index = np.flatnonzero(free)
        goal_cell = int(free_index[np.argmin(np.linalg.norm(self.centres[free_index] - goal, axis=-1))])
        cost = 1.0 + self.clearance_cost * np.maximum(0.0, self.preferred_clearance_m - clearance)
        distance = _grid_dijkstra(grid, cost, goal_cell, self.resolution_m)
        reachable = np.isfinite(distance)
        # Blocked or unreachable cells point at the nearest reachable one; reachable ones descend.
        _, (near_x, near_y) = ndimage.distance_transform_edt(~reachable.reshape(nx, ny), return_indices=True)
        nearest = (near_x * ny + near_y).reshape(-1)
        padded = np.pad(distance.reshape(nx, ny), 1, constant_values=np.inf)
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        around = np.stack([padded[ix + 1 + dx, iy + 1 + dy] for dx, dy in _NEIGHBOURS], axis=-1).reshape(-1, 8)
        best = np.argmin(around, axis=-1)
        step_x, step_y = _NEIGHBOURS[best, 0], _NEIGHBOURS[best, 1]
        descend = (ix.reshape(-1) + step_x) * ny + (iy.reshape(-1) + step_y)
        improves = np.take_along_axis(around, best[:, None], axis=-1)[:, 0] < distance
        next_cell = np.where(reachable, np.where(improves, descend, np.arange(nx * ny)), nearest)
        self.next_cell[row], self.goal_cell[row], self.reachable[row] = next_cell, goal_cell, reachable

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(N,) flat cell index of each point (N, 2), clamped to the grid."""
        index = np.floor((points - self.origin) / self.resolution_m).astype(int)
        index = np.clip(index, 0, np.array(self.shape) - 1)
        return index[:, 0] * self.shape[1] + index[:, 1]

    def waypoint(self, points: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(B, 2) the point along the shortest path that each episode's point (B, 2) aims at.

        The point aims at the furthest of the next `lookahead_cells` path cells that it can see
        (the straight line to it crosses reachable cells only), so it does not cut corners; near
        the goal that is the goal itself. `rows` are the episodes of `points` (all when None).
        """
        rows = np.arange(len(points)) if rows is None else np.asarray(rows)
        cell = self.next_cell[rows, self.cell_of(points)]
        aim, seeing = cell.copy(), np.ones(len(points), dtype=bool)
        for _ in range(self.lookahead_cells - 1):
            cell = self.next_cell[rows, cell]
            seeing &= self._in_sight(rows, points, self.centres[cell])
            aim = np.where(seeing, cell, aim)
        at_goal = aim == self.goal_cell[rows]
        return np.where(at_goal[:, None], self.goals[rows], self.centres[aim])

    def direction(self, points: np.ndarray) -> np.ndarray:
        """(B, 2) unit direction along the shortest path from each episode's point to its goal."""
        offset = self.waypoint(points) - points
        length = np.linalg.norm(offset, axis=-1, keepdims=True)
        return offset / np.where(length > 0, length, 1.0)

    def _in_sight(self, rows: np.ndarray, points: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(B,) whether the segment from each point to its target crosses reachable cells only."""
        samples = int(np.ceil(self.lookahead_cells * np.sqrt(2.0))) + 1
        t = np.linspace(0.0, 1.0, samples)[1:, None, None]
        along = (points + t * (targets - points)).reshape(-1, 2)
        cells = self.cell_of(along).reshape(samples - 1, len(rows))
        return self.reachable[rows, cells].all(axis=0)


# The robot's plans keep this far beyond the reward's static margin around its disc in tight spots
# (and 40 cm more where there is room): room for an imitating student's error (docs/policy.md,
# session 3). The guide's plan and the `waypoint` observation share it, so a student that reads the
# waypoint sees the teacher's own route.
ROBOT_PLAN_MARGIN_M = 0.15


def robot_navigation_field(config, polygons: Polygons, map_margin_m: float = ROBOT_PLAN_MARGIN_M) -> NavigationField:
    """The robot's planner for a ScenarioConfig's robot and reward and the episodes' `polygons`."""
    margin = config.robot.radius_m + config.reward.static_distance_m + map_margin_m
    return NavigationField(polygons, margin, margin + 0.4, lookahead_cells=15)


def _grid_dijkstra(free: np.ndarray, cost: np.ndarray, source: int, resolution_m: float) -> np.ndarray:
    """Path cost from `source` to every cell over 8-connected free cells (a step costs its length
    times the mean `cost` of its two cells); inf where unreachable."""
    nx, ny = free.shape
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for dx, dy in _NEIGHBOURS[4:]:  # each undirected edge once: the graph is symmetrised below
        a = index[max(0, -dx): nx - max(0, dx), max(0, -dy): ny - max(0, dy)]
        b = index[max(0, dx): nx - max(0, -dx), max(0, dy): ny - max(0, -dy)]
        a, b = a.reshape(-1), b.reshape(-1)
        both = free.reshape(-1)[a] & free.reshape(-1)[b]
        # A diagonal step may not cut a blocked corner.
        if dx and dy:
            both &= free.reshape(-1)[a + dx * ny] & free.reshape(-1)[a + dy]
        a, b = a[both], b[both]
        rows.append(a)
        cols.append(b)
        weights.append(resolution_m * np.hypot(dx, dy) * 0.5 * (cost[a] + cost[b]))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny,) * 2)
    return dijkstra(graph.tocsr(), directed=False, indices=source)


def passable(polygons: Polygons, starts: np.ndarray, goals: np.ndarray, clearance_m: float, resolution_m: float = 0.1) -> np.ndarray:
    """(B,) whether a disc keeping `clearance_m` from every obstacle can get from start to goal.

    Conservative by up to one cell diagonal (NavigationField.clearance is a lower bound). Used to
    redraw layouts the robot cannot traverse, e.g. beds on opposite walls closer than a slalom.
    """
    grid = NavigationField(polygons, clearance_m, resolution_m=resolution_m)
    nx, ny = grid.shape
    ok = np.zeros(polygons.batch, dtype=bool)
    start_cells, goal_cells = grid.cell_of(starts), grid.cell_of(goals)
    for row in range(polygons.batch):
        free = grid.clearance(polygons.vertices[row], polygons.vertex_count[row]) >= clearance_m
        labels, _ = ndimage.label(free.reshape(nx, ny), structure=np.ones((3, 3)))
        labels = labels.reshape(-1)
        ok[row] = labels[start_cells[row]] != 0 and labels[start_cells[row]] == labels[goal_cells[row]]
    return ok
