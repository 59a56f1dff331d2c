"""Scenario layouts and bounded-work placement of the robot, the humans and the furniture.

A layout answers four questions for a batch of episodes being reset: where the static obstacles
are, where the robot starts and goes, where candidate humans could start and go, and where a
human goes next. Placement is random sequential adsorption as in DS-RNN's crowd_sim (a human is
accepted when it keeps `radius_i + radius_j + discomfort` from every earlier agent's position and
goal), but with bounded work: a fixed number of candidates per human and round, a fixed number of
rounds, then a restart of that episode, and after a fixed number of restarts a ConfigError saying
the density cannot be placed. DS-RNN instead retries forever and hangs once a configuration jams.
Restarting only the jammed episodes keeps DS-RNN's distribution (RSA conditioned on finishing).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from conav_drake.config import ConfigError
from conav_drake.world.config import ScenarioConfig
from conav_drake.world.geometry import (
    Edges,
    Polygons,
    box_vertices,
    distance_to_obstacles,
    edges_of,
    inside_polygons,
    pack_polygons,
    regular_polygon_vertices,
)
from conav_drake.world.navigation import passable

# Humans keep this much room from furniture and walls when placed (their goals too).
_OBSTACLE_CLEARANCE_M = 0.1
# Absent humans (episodes with fewer than N) wait here, far from everything, and are masked out.
PARKED_POSITION_M = 1.0e4


def _clearance(points: np.ndarray, polygons: Polygons, edges: Edges | None = None) -> np.ndarray:
    """(n, Q) distance from points (n, Q, 2) to the obstacles of their episode (inf if none)."""
    if polygons.vertices.shape[1] == 0:
        return np.full(points.shape[:2], np.inf)
    edges = edges_of(polygons) if edges is None else edges
    return distance_to_obstacles(points, edges, inside_polygons(points, polygons))


def clear_of_obstacles(points: np.ndarray, radius: np.ndarray, polygons: Polygons, edges: Edges) -> np.ndarray:
    """(n, k) whether discs of radius (n,) at points (n, k, 2) keep the placement clearance from obstacles."""
    return _clearance(points, polygons, edges) > radius[:, None] + _OBSTACLE_CLEARANCE_M


# Furniture: (length, depth) of each box kind; discs are people as (diameter, diameter).
_FURNITURE_BOXES = {"beds": (2.1, 1.0), "chairs": (0.5, 0.5), "carts": (0.8, 0.5)}
_FURNITURE_DISCS = {"standing_people": 0.25, "sitting_people": 0.35}  # radius


def furniture_items(counts) -> list[tuple[str, tuple[float, float]]]:
    """(shape, (length, depth)) per piece of a FurnitureConfig, shape "box" or "disc"."""
    items = [("box", size) for name, size in _FURNITURE_BOXES.items() for _ in range(getattr(counts, name))]
    return items + [("disc", (2 * r, 2 * r)) for name, r in _FURNITURE_DISCS.items() for _ in range(getattr(counts, name))]


def _piece_vertices(shape: str, size, centre: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, 8, 2) vertices of n pieces (a box uses the first 4)."""
    vertices = np.zeros((len(centre), 8, 2))
    if shape == "box":
        vertices[:, :4] = box_vertices(centre, np.array(size), yaw)
    else:
        vertices[:] = regular_polygon_vertices(centre, np.full(len(centre), size[0] / 2))
    return vertices


def _room(half_x: float, half_y: float, pieces: np.ndarray, items) -> Polygons:
    """Four walls around [-half_x, half_x] x [-half_y, half_y] plus the pieces (n, items, 8, 2)."""
    walls = [
        np.array([[-half_x, -half_y], [half_x, -half_y]]),
        np.array([[half_x, half_y], [-half_x, half_y]]),
        np.array([[-half_x, half_y], [-half_x, -half_y]]),
        np.array([[half_x, -half_y], [half_x, half_y]]),
    ]
    n = len(pieces)
    vertices = np.zeros((n, len(walls) + len(items), 8, 2))
    counts = np.zeros((n, len(walls) + len(items)), dtype=int)
    for w, wall in enumerate(walls):
        vertices[:, w, :2], counts[:, w] = wall, 2
    vertices[:, len(walls):] = pieces
    counts[:, len(walls):] = [4 if shape == "box" else 8 for shape, _ in items]
    return Polygons(vertices, counts)


def _redraw_jammed(draw, n: int, restarts: int, error: str) -> np.ndarray:
    """Calls draw(m) -> (pieces (m, ...), jammed (m,)) until every one of n episodes is unjammed."""
    pieces, todo = None, np.arange(n)
    for _attempt in range(restarts + 1):
        drawn, jammed = draw(len(todo))
        if pieces is None:
            pieces = np.zeros((n, *drawn.shape[1:]))
        pieces[todo[~jammed]] = drawn[~jammed]
        todo = todo[jammed]
        if len(todo) == 0:
            return pieces
    raise ConfigError(error)


class Layout:
    """Base class: a layout without static obstacles."""

    has_obstacles = False

    def __init__(self, config: ScenarioConfig):
        self.config = config

    def obstacles(self, rng: np.random.Generator, n: int) -> Polygons:
        return Polygons.empty(n)

    def robot_start_goal(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def human_candidates(self, rng, speed: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Candidate (start, goal) pairs (n, k, 2) each for humans with preferred speeds (n,)."""
        raise NotImplementedError

    def goal_candidates(self, rng, position: np.ndarray, speed: np.ndarray, k: int) -> np.ndarray:
        """Candidate next goals (m, k, 2) for humans at position (m, 2)."""
        raise NotImplementedError


class CircleCrossing(Layout):
    """DS-RNN's circle crossing (crowd_sim.generate_circle_crossing_human)."""

    def _on_circle(self, rng, speed: np.ndarray, k: int) -> np.ndarray:
        radius = self.config.circle_crossing.circle_radius_m
        angle = rng.random((len(speed), k)) * 2.0 * np.pi
        # DS-RNN: noise (U - 0.5) * v_pref on each axis, v_pref = 1 for a static human.
        scale = np.where(speed > 0.0, speed, 1.0)[:, None, None]
        noise = (rng.random((len(speed), k, 2)) - 0.5) * scale
        return radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1) + noise

    def robot_start_goal(self, rng, n):
        radius = self.config.circle_crossing.circle_radius_m
        travel = self.config.circle_crossing.robot_min_travel_m
        start, goal = np.zeros((n, 2)), np.zeros((n, 2))
        todo = np.arange(n)
        for _ in range(self.config.placement_restarts + 1):
            draws = rng.uniform(-radius, radius, (len(todo), 64, 4))
            ok = np.linalg.norm(draws[..., :2] - draws[..., 2:], axis=-1) >= travel
            first = np.argmax(ok, axis=1)
            pick = draws[np.arange(len(todo)), first]
            done = ok.any(axis=1)
            start[todo[done]], goal[todo[done]] = pick[done, :2], pick[done, 2:]
            todo = todo[~done]
            if len(todo) == 0:
                return start, goal
        raise ConfigError(f"circle_crossing.robot_min_travel_m: {travel} m is too far for a circle of {radius} m")

    def human_candidates(self, rng, speed, k):
        start = self._on_circle(rng, speed, k)
        return start, -start

    def goal_candidates(self, rng, position, speed, k):
        return self._on_circle(rng, speed, k)


class HospitalCorridor(Layout):
    """A corridor along x: walls, furniture and static people along the walls, walkers both ways."""

    has_obstacles = True
    _GAP_M = 0.3  # between pieces along the corridor
    _KEEP_FREE_M = 1.0  # no furniture this close (in x) to the robot's start and goal

    def __init__(self, config):
        super().__init__(config)
        self.items = furniture_items(config.hospital_corridor)

    def obstacles(self, rng, n):
        c = self.config.hospital_corridor
        # Pieces along the walls, never overlapping in x (so one side is always free to pass);
        # episodes whose pieces jam are redrawn, a bounded number of times.
        pieces = _redraw_jammed(
            lambda m: self._furniture(rng, m), n, self.config.placement_restarts,
            "hospital_corridor: the furniture does not fit along the corridor "
            f"(length_m={c.length_m}); use fewer beds/chairs/carts/people or a longer corridor",
        )
        return _room(c.length_m / 2, c.width_m / 2, pieces, self.items)

    def _furniture(self, rng, n):
        """Vertices (n, items, 8, 2) of the furniture (boxes use the first 4), and jammed episodes."""
        c = self.config.hospital_corridor
        half_l, half_w = c.length_m / 2, c.width_m / 2
        intervals = np.zeros((n, 0, 2))
        keep_free = np.array([[c.robot_start_x_m, c.goal_x_m]])
        pieces = np.zeros((n, len(self.items), 8, 2))
        jammed = np.zeros(n, dtype=bool)
        # A jammed corridor is redrawn whole; a few hundred positions per piece are plenty.
        k = self.config.placement_candidates * 8
        for i, (kind, (length, depth)) in enumerate(self.items):
            x = rng.uniform(-half_l + length / 2 + 0.5, half_l - length / 2 - 0.5, (n, k))
            lo, hi = x - length / 2 - self._GAP_M, x + length / 2 + self._GAP_M
            free = ~np.any((lo[..., None] < intervals[:, None, :, 1]) & (hi[..., None] > intervals[:, None, :, 0]), axis=-1)
            free &= np.all(np.abs(x[..., None] - keep_free[:, None, :]) > self._KEEP_FREE_M + length / 2, axis=-1)
            jammed |= ~free.any(axis=1)
            choice = x[np.arange(n), np.argmax(free, axis=1)]
            intervals = np.concatenate([intervals, np.stack([choice - length / 2, choice + length / 2], -1)[:, None]], 1)
            side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
            centre = np.stack([choice, side * (half_w - depth / 2 - 0.05)], axis=-1)
            pieces[:, i] = _piece_vertices(kind, (length, depth), centre, np.zeros(n))
        return pieces, jammed

    def robot_start_goal(self, rng, n):
        c = self.config.hospital_corridor
        centre = 0.0
        if c.keep_right:
            # The robot heads +x, so its right is -y: the middle of the strip its disc can use
            # there while keeping the static margin (plus 0.15 m) from the wall.
            reach = c.width_m / 2 - self.config.robot.radius_m - self.config.reward.static_distance_m - 0.15
            centre = -max(reach - 0.15, 0.0)
        start = np.stack([np.full(n, c.robot_start_x_m), centre + rng.uniform(-0.15, 0.15, n)], axis=-1)
        goal = np.stack([np.full(n, c.goal_x_m), centre + rng.uniform(-0.15, 0.15, n)], axis=-1)
        return start, goal

    def _lane_y(self, rng, towards_positive: np.ndarray) -> np.ndarray:
        """Walkers' lateral positions: anywhere across, or in the right half for their heading."""
        c = self.config.hospital_corridor
        edge = c.width_m / 2 - 0.5
        if not c.keep_right:
            return rng.uniform(-edge, edge, towards_positive.shape)
        # Heading +x the right is -y; heading -x it is +y.
        side = np.where(towards_positive, -1.0, 1.0)
        return side * rng.uniform(c.lane_gap_m, edge, towards_positive.shape)

    def _end_goal(self, rng, towards_positive: np.ndarray):
        c = self.config.hospital_corridor
        x = np.where(towards_positive, 1.0, -1.0) * (c.length_m / 2 - 1.0)
        return np.stack([x, self._lane_y(rng, towards_positive)], axis=-1)

    def human_candidates(self, rng, speed, k):
        c = self.config.hospital_corridor
        towards_positive = rng.random((len(speed), k)) < 0.5
        half_l = c.length_m / 2
        x = rng.uniform(-half_l + 0.5, half_l - 0.5, towards_positive.shape)
        start = np.stack([x, self._lane_y(rng, towards_positive)], axis=-1)
        return start, self._end_goal(rng, towards_positive)

    def goal_candidates(self, rng, position, speed, k):
        # Walk to the far end: the end the human is not at.
        return self._end_goal(rng, np.repeat((position[:, 0] < 0.0)[:, None], k, axis=1))


class WardCrossing(CircleCrossing):
    """Circle crossing in a walled hall with furniture standing about (ScenarioConfig.ward_crossing)."""

    has_obstacles = True

    def __init__(self, config):
        super().__init__(config)
        self.items = furniture_items(config.ward_crossing)

    def obstacles(self, rng, n):
        c = self.config.ward_crossing
        pieces = _redraw_jammed(
            lambda m: self._furniture(rng, m), n, self.config.placement_restarts,
            f"ward_crossing: the furniture does not fit within furniture_half_spread_m={c.furniture_half_spread_m} "
            f"keeping furniture_gap_m={c.furniture_gap_m}; use fewer pieces, a wider spread or a smaller gap",
        )
        return _room(c.hall_half_size_m, c.hall_half_size_m, pieces, self.items)

    def _furniture(self, rng, n):
        """Pieces at random positions and headings, each keeping the gap from the earlier ones'
        bounding circles; episodes where a piece finds no room are jammed."""
        c = self.config.ward_crossing
        k = self.config.placement_candidates * 8
        pieces = np.zeros((n, len(self.items), 8, 2))
        placed_centre = np.zeros((n, 0, 2))
        placed_radius = np.zeros((0,))
        jammed = np.zeros(n, dtype=bool)
        rows = np.arange(n)
        for i, (shape, size) in enumerate(self.items):
            reach = 0.5 * float(np.hypot(*size))
            centre = rng.uniform(-c.furniture_half_spread_m, c.furniture_half_spread_m, (n, k, 2))
            gap = np.linalg.norm(centre[:, :, None] - placed_centre[:, None], axis=-1) - placed_radius - reach
            free = np.all(gap >= c.furniture_gap_m, axis=-1)
            jammed |= ~free.any(axis=1)
            choice = centre[rows, np.argmax(free, axis=1)]
            pieces[:, i] = _piece_vertices(shape, size, choice, rng.uniform(0.0, np.pi, n))
            placed_centre = np.concatenate([placed_centre, choice[:, None]], axis=1)
            placed_radius = np.append(placed_radius, reach)
        return pieces, jammed


class FreeForm(Layout):
    """Obstacles and regions from YAML (ScenarioConfig.free_form)."""

    def __init__(self, config):
        super().__init__(config)
        form = config.free_form
        polygons = []
        for obstacle in form.obstacles:
            if obstacle.polygon is not None:
                polygons.append(np.asarray(obstacle.polygon, float))
            elif obstacle.segment is not None:
                polygons.append(np.asarray(obstacle.segment, float))
            elif obstacle.box is not None:
                cx, cy, length, width, yaw = obstacle.box
                polygons.append(box_vertices([cx, cy], [length, width], yaw))
            else:
                cx, cy, r = obstacle.disc
                polygons.append(regular_polygon_vertices([cx, cy], r))
        self.polygons = polygons
        self.has_obstacles = bool(polygons)
        self.spawn = np.array([[r.x_min, r.y_min, r.x_max, r.y_max] for r in form.human_spawn_regions])
        self.goals = np.array([[r.x_min, r.y_min, r.x_max, r.y_max] for r in form.human_goal_regions])
        self.robot_start = form.robot_start_region
        self.robot_goal = form.robot_goal_region

    def obstacles(self, rng, n):
        width = max([len(p) for p in self.polygons] + [2])
        return pack_polygons([self.polygons] * n, max_polygons=len(self.polygons), max_vertices=width)

    @staticmethod
    def _in_regions(rng, regions: np.ndarray, shape) -> np.ndarray:
        chosen = regions[rng.integers(len(regions), size=shape)]
        u = rng.random(shape + (2,))
        return chosen[..., :2] + u * (chosen[..., 2:] - chosen[..., :2])

    def robot_start_goal(self, rng, n):
        polygons = self.obstacles(rng, n)
        margin = self.config.robot.radius_m + self.config.reward.static_distance_m
        out = []
        for region in (self.robot_start, self.robot_goal):
            box = np.array([[region.x_min, region.y_min, region.x_max, region.y_max]])
            k = self.config.placement_candidates * self.config.placement_rounds
            points = self._in_regions(rng, box, (n, k))
            ok = _clearance(points, polygons) > margin
            if not ok.any(axis=1).all():
                raise ConfigError(f"free_form: no point of region {box[0].tolist()} keeps the robot {margin:.2f} m from obstacles")
            out.append(points[np.arange(n), np.argmax(ok, axis=1)])
        return out[0], out[1]

    def human_candidates(self, rng, speed, k):
        shape = (len(speed), k)
        return self._in_regions(rng, self.spawn, shape), self._in_regions(rng, self.goals, shape)

    def goal_candidates(self, rng, position, speed, k):
        return self._in_regions(rng, np.concatenate([self.spawn, self.goals]), (len(position), k))


LAYOUTS = {"circle_crossing": CircleCrossing, "hospital_corridor": HospitalCorridor, "ward_crossing": WardCrossing, "free_form": FreeForm}


def make_layout(config: ScenarioConfig) -> Layout:
    return LAYOUTS[config.kind](config)


def valid_candidates(
    candidates: np.ndarray,
    radius: np.ndarray,
    others: np.ndarray,
    other_radius: np.ndarray,
    other_mask: np.ndarray,
    discomfort: float,
) -> np.ndarray:
    """(n, k) whether each candidate point keeps radius + other_radius + discomfort from every other.

    candidates (n, k, 2), radius (n,), others (n, M, 2), other_radius (n, M), other_mask (n, M).
    """
    # Squared distances by components: this runs on (n, k, M) arrays with k up to thousands.
    dx = candidates[:, :, None, 0] - others[:, None, :, 0]
    dy = candidates[:, :, None, 1] - others[:, None, :, 1]
    need = np.where(other_mask, radius[:, None] + other_radius + discomfort, -1.0)[:, None, :]
    return ~np.any(dx * dx + dy * dy < need * np.abs(need), axis=-1)


def _keep_clear_of_obstacles(ok, cand_start, cand_goal, radius, polygons: Polygons, edges: Edges, checked: int = 8):
    """Narrows `ok` (n, k) to candidates whose start and goal also clear the obstacles.

    Only the first `checked` candidates that passed the (cheap) human test are tested against the
    obstacles; the rest count as failed. The candidates are independent draws, so the first one
    passing both tests has the same distribution as without the cut; it only costs a redraw.
    """
    n, k = ok.shape
    m = min(checked, k)
    order = np.argsort(~ok, axis=1, kind="stable")[:, :m]  # human-valid candidates first
    rows = np.arange(n)[:, None]
    starts, goals = cand_start[rows, order], cand_goal[rows, order]
    clear = ok[rows, order] & clear_of_obstacles(starts, radius, polygons, edges) & clear_of_obstacles(goals, radius, polygons, edges)
    narrowed = np.zeros_like(ok)
    narrowed[rows, order] = clear
    return narrowed


def place_humans(
    rng: np.random.Generator,
    layout: Layout,
    polygons: Polygons,
    robot_start: np.ndarray,
    robot_goal: np.ndarray,
    radius: np.ndarray,
    speed: np.ndarray,
    present: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Starts and goals (n, N, 2) of the present humans; and which episodes jammed (n,) and must restart."""
    config = layout.config
    n, count = radius.shape
    k = config.placement_candidates
    discomfort = config.reward.discomfort_distance_m
    robot_radius = config.robot.radius_m
    start = np.full((n, count, 2), PARKED_POSITION_M)
    start += np.arange(count)[None, :, None] * 10.0  # parked humans stay apart from each other
    goal = start.copy()
    # Earlier agents' positions and goals, as DS-RNN checks them: robot start and goal, then humans.
    others = np.concatenate([robot_start[:, None], robot_goal[:, None], start, goal], axis=1)
    other_radius = np.concatenate([np.full((n, 2), robot_radius), radius, radius], axis=1)
    other_mask = np.zeros((n, 2 + 2 * count), dtype=bool)
    other_mask[:, :2] = True
    jammed = np.zeros(n, dtype=bool)
    rows_all = np.arange(n)
    edges = edges_of(polygons) if layout.has_obstacles else None
    for i in range(count):
        todo = rows_all[present[:, i] & ~jammed]
        # One round of candidates first; where none fits, 7 more rounds at once, then all the
        # rest at once: few numpy passes, and the big draw only where a spot is hard to find.
        rounds = config.placement_rounds
        for batch in (k, k * min(7, rounds - 1), k * max(rounds - 8, 0)):
            if len(todo) == 0 or batch == 0:
                break
            cand_start, cand_goal = layout.human_candidates(rng, speed[todo, i], batch)
            ok = valid_candidates(cand_start, radius[todo, i], others[todo], other_radius[todo], other_mask[todo], discomfort)
            if layout.has_obstacles:
                ok = _keep_clear_of_obstacles(ok, cand_start, cand_goal, radius[todo, i], polygons.select(todo), edges.select(todo))
            found = ok.any(axis=1)
            first = np.argmax(ok, axis=1)
            rows = todo[found]
            start[rows, i] = cand_start[found, first[found]]
            goal[rows, i] = cand_goal[found, first[found]]
            others[rows, 2 + i] = start[rows, i]
            others[rows, 2 + count + i] = goal[rows, i]
            other_mask[rows, 2 + i] = True
            other_mask[rows, 2 + count + i] = True
            todo = todo[~found]
        jammed[todo] = True
    return start, goal, jammed


@dataclass
class InitialStates:
    """Drawn starting configurations of m episodes (see `sample_initial_states`)."""

    polygons: Polygons
    robot_start: np.ndarray  # (m, 2)
    robot_goal: np.ndarray  # (m, 2)
    human_start: np.ndarray  # (m, N, 2), absent humans parked
    human_goal: np.ndarray  # (m, N, 2)
    human_radius: np.ndarray  # (m, N)
    human_speed: np.ndarray  # (m, N)
    human_present: np.ndarray  # (m, N) bool

    def __len__(self) -> int:
        return len(self.robot_start)

    def select(self, rows) -> "InitialStates":
        return InitialStates(
            self.polygons.select(rows), *(getattr(self, f.name)[rows] for f in dataclasses.fields(self)[1:])
        )

    @staticmethod
    def concatenate(parts: list["InitialStates"]) -> "InitialStates":
        polygons = Polygons(
            np.concatenate([p.polygons.vertices for p in parts]), np.concatenate([p.polygons.vertex_count for p in parts])
        )
        return InitialStates(
            polygons, *(np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(InitialStates)[1:])
        )


def sample_initial_states(rng: np.random.Generator, layout: Layout, m: int) -> InitialStates:
    """m independent starting configurations; jammed episodes are redrawn a bounded number of times."""
    config = layout.config
    n = config.humans
    parts, todo, impassable = [], m, 0
    for _attempt in range(config.placement_restarts + 1):
        polygons = layout.obstacles(rng, todo) if layout.has_obstacles else Polygons.empty(todo)
        start, goal = layout.robot_start_goal(rng, todo)
        blocked = np.zeros(todo, dtype=bool)
        if layout.has_obstacles and config.passage_margin_m is not None:
            clearance = config.robot.radius_m + config.reward.static_distance_m + config.passage_margin_m
            blocked = ~passable(polygons, start, goal, clearance)
            impassable += int(blocked.sum())
        if config.crowd.randomize_attributes:
            radius = rng.uniform(*config.crowd.radius_range_m, (todo, n))
            speed = rng.uniform(*config.crowd.speed_range_mps, (todo, n))
        else:
            radius = np.full((todo, n), config.crowd.radius_m)
            speed = np.full((todo, n), config.crowd.preferred_speed_mps)
        low = n if config.humans_min is None else config.humans_min
        count = rng.integers(low, n + 1, todo)
        present = np.arange(n)[None, :] < count[:, None]
        h_start, h_goal, jammed = place_humans(rng, layout, polygons, start, goal, radius, speed, present)
        jammed |= blocked
        drawn = InitialStates(polygons, start, goal, h_start, h_goal, radius, speed, present)
        parts.append(drawn.select(np.flatnonzero(~jammed)))
        todo = int(jammed.sum())
        if todo == 0:
            return InitialStates.concatenate(parts)
    if impassable >= todo * (config.placement_restarts + 1):
        raise ConfigError(
            f"passage_margin_m: no drawn layout of scenario {config.kind!r} lets the robot (radius_m "
            f"{config.robot.radius_m:.2f} + static_distance_m {config.reward.static_distance_m} + passage_margin_m "
            f"{config.passage_margin_m}) through from start to goal; widen the layout, remove obstacles or set it to null"
        )
    raise ConfigError(
        f"humans: could not place {n} humans in scenario {config.kind!r} within "
        f"{config.placement_restarts} restarts of {config.placement_rounds} rounds x "
        f"{config.placement_candidates} candidates: the density is too high (lower humans, or enlarge the layout)"
    )


class InitialStatePool:
    """Starting configurations drawn ahead in batches, handed out as episodes reset.

    Placement is sequential over humans, so its cost is mostly per call; drawing `batch` episodes
    per call and handing them out one reset at a time makes a reset of a few episodes cheap. The
    episodes are independent draws, so this changes which draw an episode gets, not their law.
    """

    def __init__(self, layout: Layout, batch: int = 64):
        self.layout, self.batch = layout, batch
        self.stock: InitialStates | None = None

    def clear(self) -> None:
        self.stock = None

    def take(self, rng: np.random.Generator, m: int) -> InitialStates:
        while self.stock is None or len(self.stock) < m:
            fresh = sample_initial_states(rng, self.layout, max(self.batch, m))
            self.stock = fresh if self.stock is None else InitialStates.concatenate([self.stock, fresh])
        taken, self.stock = self.stock.select(np.arange(m)), self.stock.select(np.arange(m, len(self.stock)))
        return taken
