"""Mutation check: does a behaviour test kill each hand-made mutant of the core?

Each mutant of :data:`MUTANTS` replaces one exact snippet of one source file (and must still
compile: one that does not is an error, not a kill). The script copies
the repository (its tracked and untracked, not ignored, files) to two scratch directories,
and in each, mutant after mutant: writes the mutated file, clears the numba caches the change
can reach, runs the mutant's killing tests with ``-x -q`` and the twin comparisons deselected
(``-m "not twin" -k "not matches_reference"``: a mutant must die by a behaviour test, not by
the numpy twin that may share its mistake), and puts the file back. A mutant whose tests all
pass has survived.

Run: ``python benchmarks/mutation.py [--jobs 2] [--only NAME ...] [--markdown FILE]``.
Prints a markdown table; exits 1 if a mutant survived, if its snippet is not found exactly
once in its file, or if its tests could not run (no test selected, a collection error). Two
jobs run at a time (the machine has two cores); on that machine the whole list takes about ten
minutes.

To add a mutant, append a dict to :data:`MUTANTS`: ``name`` (short, unique), ``file`` (path
from the repository root), ``original`` (an exact snippet, found once in the file),
``replacement``, ``tests`` (pytest node ids: the tests that should kill it), and, for a kernel
that others compile into theirs, ``also``: the files whose numba caches it reaches (the
neighbour filter of ``_kernels.py`` is compiled into the bay window's insert).
"""

from __future__ import annotations

import argparse
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BK = "src/baywindow/grids/_bay_kernels.py"
KK = "src/baywindow/grids/_kernels.py"
EDGES = "tests/test_behaviour_edges.py::"
BAY = "src/baywindow/grids/bay_window.py"
PLANAR = "src/baywindow/motion/planar.py"
OMNI = "src/baywindow/grids/omni.py"
MAPPER = "src/baywindow/mapper.py"
MERGE = "src/baywindow/grids/merge.py"
COMMON = "src/baywindow/grids/_common.py"
TILES = "src/baywindow/grids/tiles.py"
MAPSERVER = "src/baywindow/io/mapserver.py"
MAPFILE = "src/baywindow/io/mapfile.py"
ATOMIC = "src/baywindow/io/_atomic.py"
BATCH = "src/baywindow/batch.py"
BAG = "src/baywindow/io/bag.py"
PUBLISHER = "src/baywindow/viz/publisher.py"
MESSAGES = "src/baywindow/viz/messages.py"
OUTPUTS = "tests/test_outsider_outputs.py::"
OUTSIDER2 = "tests/test_outsider_replay2.py::"
OUTSIDER = "tests/test_outsider_replay.py::"
FILES = "tests/test_outsider_files.py::"
LIVE = "src/baywindow/live.py"
LIVE_T = "tests/test_outsider_live.py::"
ODO_T = "tests/test_live_odometry.py::"
HOKUYO = "src/baywindow/hw/hokuyo.py"
CLI = "src/baywindow/cli.py"
SURVIVES = "tests/test_live_survives.py::"
WRAPS = "tests/test_outsider_wraps.py::"
T_BAY = "tests/test_bay_window.py"
T_MOTION = "tests/test_motion.py"
T_SHIFT = "tests/test_shift_projection.py"
T_TURN = [f"{T_SHIFT}::test_a_turn_keeps_the_range_of_readings_on_column_rays",
          f"{T_SHIFT}::test_shift_turn_error_against_exact_reprojection"]
T_TRANSLATE = [f"{T_SHIFT}::test_a_point_driven_towards_changes_pane",
               f"{T_SHIFT}::test_shift_translates_as_the_transform_then_turns"]
T_CELLS = "tests/test_behaviour_cells.py"
T_FILTER = "tests/test_behaviour_filter.py"
T_FAIL = "tests/test_behaviour_failures.py"
T_OMNI = "tests/test_omni.py"
T_GLOBAL = "tests/test_global_map.py"
T_GLOBAL_B = "tests/test_behaviour_global.py"
GM = "src/baywindow/grids/global_map.py"
T_CLEAR = "tests/test_clearing.py"
T_CLEAR_HAND = [f"{T_CLEAR}::test_floor_beams_clear_their_ray_to_a_cell_before_the_hit",
                f"{T_CLEAR}::test_both_halves_of_a_fan_clear_their_own_floor",
                f"{T_CLEAR}::test_a_hit_in_the_band_shadows_what_lies_behind_it_even_when_floor_beams_pass_under",
                f"{T_CLEAR}::test_a_ray_clears_a_cell_only_through_its_central_half"]
T_DROPS = [f"{T_CLEAR}::test_drop_offs_in_front_of_a_driving_robot_are_never_free"]
T_FOV = ["tests/test_fov_by_hand.py"]
SCENES = "tests/test_outsider_scenes.py::"

#: The mutants. Plain dicts, so that the list is easy to extend (see the module docstring).
MUTANTS: list[dict] = [
    # ------------------------------------------------------------ the neighbour filter
    dict(name="filter radius doubled (plain loop)", file=KK, also=[BK],
         original="        if dx * dx + dy * dy + dz * dz < r2:\n            continue\n"
                  "        keep[pos] = i",
         replacement="        if dx * dx + dy * dy + dz * dz < 4.0 * r2:\n            continue\n"
                     "        keep[pos] = i",
         tests=[T_FILTER]),
    dict(name="filter forgets the last kept x (plain loop)", file=KK, also=[BK],
         original="        keep[pos] = i\n        pos += 1\n        lx = x\n",
         replacement="        keep[pos] = i\n        pos += 1\n",
         tests=[T_FILTER]),
    dict(name="filter max_range 22 % longer", file=KK, also=[BK],
         original="            if q > m2:\n                n_far += 1\n",
         replacement="            if q > 1.5 * m2:\n                n_far += 1\n",
         tests=[T_FILTER, f"{T_BAY}::test_points_a_kilometre_away_are_dropped_and_counted"]),
    dict(name="filter radius doubled (chains)", file=KK, also=[BK],
         original="    k = near & (dx * dx + dy * dy + dz * dz >= r2)",
         replacement="    k = near & (dx * dx + dy * dy + dz * dz >= 4.0 * r2)",
         tests=[T_FILTER]),
    dict(name="filter chain keeps its first x", file=KK, also=[BK],
         original="return (x if k else lx), (y if k else ly)",
         replacement="return (lx), (y if k else ly)",
         tests=[T_FILTER]),
    dict(name="filter mending drops chain 0", file=KK, also=[BK],
         original="    pos = counts[0]  # chain 0 started from the true state",
         replacement="    pos = 0  # chain 0 started from the true state",
         tests=[T_FILTER]),
    dict(name="filter mending never meets the guessed run", file=KK, also=[BK],
         original="                met = True  # both keep i",
         replacement="                met = False  # both keep i",
         tests=[T_FILTER]),
    # ------------------------------------------------------------ the assignment (insert)
    dict(name="column bound j > cols", file=BK,
         original="    if j >= cols:\n        j = -1",
         replacement="    if j > cols:\n        j = -1",
         tests=[T_CELLS]),
    dict(name="row rounds down", file=BK,
         original="        ri = math.floor(tv + 0.5)\n        if not (ri >= 0.0 and ri < rows):",
         replacement="        ri = math.floor(tv)\n        if not (ri >= 0.0 and ri < rows):",
         tests=[f"{T_CELLS}::test_insert_cells_and_move_on_other_geometries"]),
    # (a sector widened is an equivalent mutant: the column bound rejects what it lets in)
    dict(name="sector narrowed", file=BK,
         original="    return ((g[b + G_LOX] * y - g[b + G_LOY] * x >= 0.0)",
         replacement="    return ((g[b + G_LOX] * y - g[b + G_LOY] * x >= 0.3)",
         tests=[f"{T_BAY}::test_hand_worked_cells"]),
    dict(name="elevation sign", file=BK,
         original="    h = d - den\n",
         replacement="    h = den - d\n",
         tests=[f"{T_BAY}::test_hand_worked_cells"]),
    dict(name="farthest reading wins", file=BK,
         original="                if not dh > tie:\n                    if dh < -tie",
         replacement="                if dh > tie:\n                    if dh < -tie",
         tests=[f"{T_BAY}::test_closest_reading_wins_then_next_insert_overwrites"]),
    dict(name="insert tie rule inverted", file=BK,
         original="                    if not _tie_wins(dh, tie, fc, fr, held[s, 1], held[s, 2]):",
         replacement="                    if _tie_wins(dh, tie, fc, fr, held[s, 1], held[s, 2]):",
         tests=[f"{T_CELLS}::test_an_equal_elevation_tie_in_one_insert"]),
    dict(name="insert tie by centre without residuals", file=BK,
         original="if dh < -tie or not has_residuals:  # without residuals the first keeps it",
         replacement="if dh < -tie:  # without residuals the first keeps it",
         tests=[f"{T_CELLS}::test_an_equal_elevation_tie_in_one_insert"]),
    dict(name="merge replaces instead of averaging", file=BK,
         original="                held[s, 0] = old + dh * w",
         replacement="                held[s, 0] = old + dh",
         tests=[f"{T_BAY}::test_merging_averages_noise_away"]),
    dict(name="column residual sign", file=BK,
         original="np.int16(min(max(np.rint(frac * RESIDUAL_SCALE), -Q_MAX), Q_MAX))",
         replacement="np.int16(min(max(np.rint(-frac * RESIDUAL_SCALE), -Q_MAX), Q_MAX))",
         tests=[f"{T_BAY}::test_hand_worked_cells"]),
    dict(name="floor reach keeps the nearest", file=BK,
         original="                if rng > reach[k * ucols + j]:",
         replacement="                if rng < reach[k * ucols + j]:",
         tests=[f"{T_BAY}::test_floor_reach_is_the_farthest_floor_reading_while_the_robot_stands"]),
    # ------------------------------------------------------------ transform compensation
    dict(name="rigid motion: rotation sign", file=PLANAR, also=[BK],
         original="        points[m, 0] = c * x + s * y",
         replacement="        points[m, 0] = c * x - s * y",
         tests=[f"{T_MOTION}::test_every_kept_reading_is_where_the_motion_says"]),
    dict(name="de-skew: the beam's share of the motion reversed", file=PLANAR,
         original="        f = 1.0 - beams[m] / last",
         replacement="        f = beams[m] / last",
         tests=["tests/test_sim.py::test_mapper_deskews_a_moving_robot"]),
    dict(name="pane geometry: distance D of the wrong sign", file=BK,
         original="        g[G_D] = -(p.normal @ p.origin)",
         replacement="        g[G_D] = p.normal @ p.origin",
         tests=[f"{T_BAY}::test_hand_worked_cells"]),
    dict(name="move: farther reading wins", file=BK,
         original="                    if _tie_wins(h - c_h[uo], tie,",
         replacement="                    if _tie_wins(c_h[uo] - h, tie,",
         tests=[f"{T_MOTION}::test_motion_then_inverse_gives_back_the_cells",
                f"{T_MOTION}::test_every_kept_reading_is_where_the_motion_says"]),
    dict(name="hosted reading's home on the wrong side", file=BK,
         original="    if f & HOME_PREV:\n        home = j - 1",
         replacement="    if f & HOME_PREV:\n        home = j + 1",
         tests=[f"{T_MOTION}::test_every_kept_reading_is_where_the_motion_says"]),
    dict(name="derived cells ignore run adjacency", file=BK,
         original="if runs[ma] == runs[mb] and seqs[mb] == seqs[ma] + 1 and c_tc[c] > c_tc[a]:",
         replacement="if c_tc[c] > c_tc[a]:",
         tests=[f"{T_CELLS}::test_a_gap_the_sensor_saw_is_never_bridged"]),
    dict(name="derived cells bridge any distance", file=BK,
         original="    max_gap = 2.0 * math.sqrt(2.0) * resolution",
         replacement="    max_gap = 20.0 * math.sqrt(2.0) * resolution",
         tests=[f"{T_MOTION}::test_derived_cells_never_stand_away_from_readings"]),
    dict(name="gather: a run goes on across an empty column", file=BK,
         original="                if not (f & FILLED):\n                    run += 1\n"
                  "                    seq = 0\n                    continue",
         replacement="                if not (f & FILLED):\n                    continue",
         tests=[f"{T_CELLS}::test_a_gap_the_sensor_saw_is_never_bridged"]),
    # ------------------------------------------------------------ shift compensation
    dict(name="shift turns the wrong way", file=BAY,
         original="self.flags, self.stamp, -shifted,",
         replacement="self.flags, self.stamp, shifted,",
         tests=T_TURN),
    dict(name="equation 2 dropped (no elevation correction)", file=BK,
         original="        moved = m * fa[t] + fb[t]",
         replacement="        moved = m",
         tests=T_TURN),
    dict(name="equation 2 sign: source and destination swapped", file=BAY,
         original="                k = (dist[t] * rng[s]) / (rng[t] * dist[s])",
         replacement="                k = (dist[t] * rng[t]) / (rng[s] * dist[s])",
         tests=T_TURN),
    dict(name="equation 2: factors of the other direction", file=BAY,
         original="fa, fb = self._shift_factors[0 if back else 1]",
         replacement="fa, fb = self._shift_factors[1 if back else 0]",
         tests=T_TURN),
    dict(name="equation 2: the dissertation's linear term as default", file=BAY,
         original="        self._shift_factors = self.shift_factors()",
         replacement="        self._shift_factors = self.shift_factors(\"equation2\")",
         tests=T_TURN),
    dict(name="shift: yaw steps rounded down", file=BAY,
         original="            target = math.floor(self._yaw_acc / self.step_angle + 0.5)",
         replacement="            target = math.floor(self._yaw_acc / self.step_angle)",
         tests=T_TURN),
    dict(name="shift: translation the wrong way", file=BAY,
         original="            _m, _n, left, merged, hosted, derived, _s = "
                  "self._move_transform(dx, dy, 0.0)",
         replacement="            _m, _n, left, merged, hosted, derived, _s = "
                     "self._move_transform(-dx, -dy, 0.0)",
         tests=T_TRANSLATE),
    dict(name="shift: translation as the former elevation offset", file=BAY,
         original="            _m, _n, left, merged, hosted, derived, _s = "
                  "self._move_transform(dx, dy, 0.0)",
         replacement="            n = self.panes[1].normal[:2] @ (dx, dy)\n"
                     "            self.elevation_layer[self.filled_mask()] -= n",
         tests=T_TRANSLATE),
    dict(name="move: yaw not wrapped", file=BAY,
         original="    dyaw = math.remainder(dyaw, _TWO_PI)",
         replacement="    dyaw = dyaw",
         tests=[T_FAIL]),
    dict(name="move: no check of absurd motions", file=BAY,
         original="        if abs(v) > MAX_MOVE:",
         replacement="        if abs(v) > MAX_MOVE * 1e30:",
         tests=[T_FAIL]),
    # ------------------------------------------------------------ the omni map
    dict(name="omni sub-cell offset sign", file=OMNI,
         original="pose.x - cx, pose.y - cy,",
         replacement="cx - pose.x, cy - pose.y,",
         tests=[T_OMNI]),
    dict(name="omni rotation sign", file=KK,
         original="        mx = cos_yaw * x - sin_yaw * y + rel_x",
         replacement="        mx = cos_yaw * x + sin_yaw * y + rel_x",
         tests=[T_OMNI]),
    dict(name="omni ceiling value sign", file=KK,
         original="            value = ceiling_height - height\n        grid = floor",
         replacement="            value = height - ceiling_height\n        grid = floor",
         tests=[T_OMNI]),
    dict(name="omni grid centre not snapped to the nearest cell", file=OMNI,
         original="        target = (math.floor((pose.x - ax) / self.resolution + 0.5),",
         replacement="        target = (math.floor((pose.x - ax) / self.resolution),",
         tests=[T_OMNI]),
    # ------------------------------------------------------------ the global map's assign
    dict(name="global assign: nearest the floor wins", file=KK,
         original="        if z < ceiling_threshold:\n"
                  "            if (old == UNKNOWN_MM or abs(mm) > abs(old)",
         replacement="        if z < ceiling_threshold:\n"
                     "            if (old == UNKNOWN_MM or abs(mm) < abs(old)",
         tests=[T_GLOBAL_B, f"{T_CLEAR}::test_the_reading_farthest_from_the_floor_wins_a_cell_so_drops_stay_occupied"]),  # noqa: E501
    dict(name="global assign: column rounds down", file=KK,
         original="        fj = math.floor(x * inv_r + 0.5)\n"
                  "        fi = math.floor(y * inv_r + 0.5)\n"
                  "        i = int(fi)",
         replacement="        fj = math.floor(x * inv_r)\n"
                     "        fi = math.floor(y * inv_r + 0.5)\n"
                     "        i = int(fi)",
         tests=[f"{T_GLOBAL_B}::test_the_map_puts_each_point_in_the_cell_of_its_nearest_centre"]),
    dict(name="global assign: ceiling value sign", file=KK,
         original="        elif t >= 0:\n"
                  "            mm = min(max(round((ceiling_height - z) * 1000.0), -32767.0), 32767.0)",  # noqa: E501
         replacement="        elif t >= 0:\n"
                     "            mm = min(max(round((z - ceiling_height) * 1000.0), -32767.0), 32767.0)",  # noqa: E501
         tests=[T_GLOBAL_B, f"{T_GLOBAL}::test_ceiling_split_and_values"]),
    dict(name="global assign: overwrite ignored", file=KK,
         original="    if overwrite:\n        for n in range(n_points):",
         replacement="    if False:\n        for n in range(n_points):",
         tests=[T_GLOBAL_B]),
    dict(name="global assign: stamp not written", file=KK,
         original="        stamp[row, col] = stamp_value\n        n_assigned += 1",
         replacement="        n_assigned += 1",
         tests=[T_GLOBAL_B]),
    dict(name="global assign: a floor reading makes an unknown cell free", file=KK,
         original="            old = UNKNOWN_MM if t < 0 else fl[np.uint64((t << (2 * TILE_SHIFT)) + cell)]\n"  # noqa: E501
                  "            if old == UNKNOWN_MM and -drop_below < z <= obstacle_threshold:",
         replacement="            old = UNKNOWN_MM if t < 0 else fl[np.uint64((t << (2 * TILE_SHIFT)) + cell)]\n"  # noqa: E501
                     "            if False:",
         tests=[f"{T_CLEAR}::test_floor_readings_alone_do_not_make_a_cell_free"]),
    # ------------------------------------------------------------ free space: the fans' rays
    dict(name="fan: a hit in the band casts no shadow", file=KK,
         original="        if obstacle_threshold < h < ceiling_threshold:\n"
                  "            start = R - margin",
         replacement="        if obstacle_threshold < h < ceiling_threshold:\n"
                     "            start = R + 100.0",
         tests=T_CLEAR_HAND),
    dict(name="fan: floor beams clear past the shadow", file=KK,
         original="        d1 = min(R - margin, shadow[hp])",
         replacement="        d1 = R - margin",
         tests=T_CLEAR_HAND),
    dict(name="fan: floor beams clear up to their hit", file=KK,
         original="        d1 = min(R - margin, shadow[hp])",
         replacement="        d1 = min(R, shadow[hp])",
         tests=T_CLEAR_HAND),
    dict(name="fan: a floor run goes on into the other half-plane", file=KK,
         original="            if (run_far >= 0 and hp == run_hp and d0 <= run_d1 + RUN_TOUCH",
         replacement="            if (run_far >= 0 and d0 <= run_d1 + RUN_TOUCH",
         tests=T_CLEAR_HAND),
    dict(name="integration: the window's old readings folded in again", file=BAY,
         original="        return min(max(tick, 0), _STAMP_TOP + 1)",
         replacement="        return 0",
         tests=[f"{T_CLEAR}::test_a_window_reading_not_read_again_stops_keeping_what_left"]),
    dict(name="integration: a reading not yet folded in dropped by the horizon",
         file=MAPPER,
         original="                   else max(age, st - prev + 2.0 * LOCAL_STAMP_TICK))",
         replacement="                   else age)",
         tests=[f"{T_CLEAR}::test_a_reading_is_folded_in_even_when_the_next_scan_comes_late"]),
    dict(name="fan: a ray clears a cell off its centre", file=KK,
         original="        elif abs(fc - col) > 0.25 or abs(fr - row) > 0.25:\n            continue",  # noqa: E501
         replacement="        elif abs(fc - col) > 0.5 or abs(fr - row) > 0.5:\n            continue",  # noqa: E501
         tests=T_CLEAR_HAND),
    dict(name="fan: a ray clears a drop", file=KK,
         original="        if not (v == UNKNOWN_MM or v > thr_mm):\n"
                  "            # free (or a drop)",
         replacement="        if not (v == UNKNOWN_MM or v > thr_mm or v < 0):\n"
                     "            # free (or a drop)",
         tests=[f"{T_CLEAR}::test_a_ray_above_the_floor_never_clears_a_drop"]),
    dict(name="fan: drops marked only where the beam ran drop_below deep", file=KK,
         original="    d = oz / -slope + DROP_EDGE  # past where the beam went under the floor's plane",  # noqa: E501
         replacement="    d = (oz + drop_below) / -slope",
         tests=[f"{T_CLEAR}::test_a_drop_is_marked_from_where_its_beam_went_under_the_floor",
                f"{SCENES}test_stairs_and_hole_cells_are_never_free"]),
    dict(name="fan: a pair that falls into a hole clears it", file=KK,
         original="        if points[p if far == n else n, 2] - points[far, 2] > DIP:\n"
                  "            continue",
         replacement="        if points[p if far == n else n, 2] - points[far, 2] > 1e9:\n"
                     "            continue",
         tests=[f"{T_CLEAR}::test_two_floor_hits_with_a_fall_between_them_show_no_floor"]),
    dict(name="fan: a face falling under the floor does not shadow", file=KK,
         original="            if rise > FACE_DIP and rise > abs(rng[m] - rng[n]):\n"
                  "                steep = True",
         replacement="            if rise > FACE_DIP and rise > abs(rng[m] - rng[n]) + 1e9:\n"
                     "                steep = True",
         tests=[f"{T_CLEAR}::test_a_face_falling_under_the_floor_shadows_the_plane_from_where_its_beam_went_under",
                f"{SCENES}test_stairs_and_hole_cells_are_never_free"]),
    dict(name="fan: a ramp down taken for a face under the floor", file=KK,
         original="            return False  # the floor under the plane is there: a ramp or a shallow pit",  # noqa: E501
         replacement="            pass",
         tests=[f"{T_CLEAR}::test_a_face_falling_under_the_floor_shadows_the_plane_from_where_its_beam_went_under",
                f"{SCENES}test_gentle_ramps_come_out_free"]),
    dict(name="occupancy: a free cell beside a drop stays free", file=GM,
         original="            edge |= pd[..., 1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]",
         replacement="            pass",
         tests=[f"{T_CLEAR}::test_a_free_cell_beside_a_drop_is_unknown_in_the_occupancy"]),
    dict(name="fan: no check of the gap between floor hits", file=KK,
         original="        if R - near > resolution + 2.0 * spacing:",
         replacement="        if R - near > 1e9:",
         tests=[f"{T_CLEAR}::test_a_gap_between_floor_hits_is_not_cleared"]),
    dict(name="fan: an obstacle's memory ignored", file=KK,
         original="                                <= memory_ticks):",
         replacement="                                <= 0):",
         tests=[f"{T_CLEAR}::test_an_obstacle_unseen_for_its_memory_is_cleared_by_a_ray_through_its_centre"]),
    dict(name="fan: a hit does not refresh its obstacle", file=KK,
         original="and floor[row, col] > thr_mm:\n"
                  "                stamp[row, col] = stamp_value",
         replacement="and floor[row, col] > thr_mm:\n"
                     "                pass",
         tests=[f"{T_CLEAR}::test_an_obstacle_unseen_for_its_memory_is_cleared_by_a_ray_through_its_centre"]),
    dict(name="fan: drops not marked", file=KK,
         original="        if hp >= 0 and h <= -drop_below and oz > 0.0:",
         replacement="        if False:",
         tests=[f"{T_CLEAR}::test_a_drop_shadows_from_where_its_beam_went_under_the_floor"]),
    dict(name="occupancy: drops are free", file=GM,
         original="    occ = np.where((f > obstacle_mm) | (f <= -drop_mm), OCCUPIED, FREE)",
         replacement="    occ = np.where((f > obstacle_mm) | (f < -32767), OCCUPIED, FREE)",
         tests=[f"{T_CLEAR}::test_a_drop_shadows_from_where_its_beam_went_under_the_floor"]),
    dict(name="occupancy: the comb is bridged beside an obstacle", file=GM,
         original="    occ[(occ == UNKNOWN) & between & ~near] = FREE",
         replacement="    occ[(occ == UNKNOWN) & between] = FREE",
         tests=[f"{T_CLEAR}::test_occupancy_bridges_a_one_cell_comb_but_never_next_to_an_obstacle"]),
    dict(name="fan: a low hit short of a tall face marks its cell", file=KK,
         original="            if h < mark_below and row >= 0 and (sure or not _tall_face(",
         replacement="            if h < mark_below and row >= 0 and (True or not _tall_face(",
         tests=[f"{T_CLEAR}::test_a_walls_low_hits_that_noise_brought_short_do_not_mark_the_"
                "cell_before_it"]),
    dict(name="integration: a short reading of the next cell's face written", file=KK,
         original="    spill = math.isfinite(sx) and math.isfinite(sy) and classes",
         replacement="    spill = False",
         tests=[f"{T_CLEAR}::test_a_windows_short_reading_of_the_next_cells_face_writes_"
                "nothing"]),
    dict(name="fan: a hit pins its reading's own square, not the one behind", file=KK,
         original="                    hb_ = hit_bit(fr2 - frow, fc2 - fcol)",
         replacement="                    hb_ = hit_bit(_fr - frow, _fc - fcol)",
         tests=[f"{T_CLEAR}::test_a_steps_face_readings_pin_a_square_behind_the_face"]),
    dict(name="fan: a face's hits not averaged (one reading's slack)", file=KK,
         original="FACE_RUN = 3",
         replacement="FACE_RUN = 0",
         tests=[f"{T_CLEAR}::test_a_face_read_by_several_beams_pins_its_cell_where_one_"
                "reading_would_not"]),
    dict(name="fan: a hit pins its reading's cell, not its face's", file=KK,
         original="                    hits[frow, fcol] = ((hits[frow, fcol] | hb_)",
         replacement="                    hits[row, col] = ((hits[row, col] | hb_)",
         tests=[f"{T_CLEAR}::test_a_short_reading_of_a_face_in_the_next_cell_pins_that_cell_"
                "not_its_own"]),
    dict(name="fan: a hit in a wedge's fill takes nothing back", file=KK,
         original="        if row >= 0 and floor[row, col] == WEDGE_MM:",
         replacement="        if False:",
         tests=[f"{T_CLEAR}::test_a_person_the_wedge_filled_over_is_unknown_once_a_beam_"
                "finds_them"]),
    dict(name="fan: no watch beside an obstacle passed", file=KK,
         original="            if 0 <= r2 < rows and 0 <= c2 < cols and floor[r2, c2] == "
                  "UNKNOWN_MM:\n                continue",
         replacement="            if False:\n                continue",
         tests=[f"{T_CLEAR}::test_a_ray_grazing_a_desks_corner_leaves_the_desks_unseen_side_"
                "unknown"]),
    dict(name="fan: the watch looks along the line, not beside it", file=KK,
         original="        if abs(dc * uy - dr * ux) < abs(dc * ux + dr * uy):",
         replacement="        if abs(dc * uy - dr * ux) > abs(dc * ux + dr * uy):",
         tests=[f"{T_CLEAR}::test_a_ray_grazing_a_desks_corner_leaves_the_desks_unseen_side_"
                "unknown"]),
    dict(name="guard: one square along a side is enough", file=GM,
         original="            shown &= ~faces | ((crossed >= GUARD_SQUARES) & ~drop)",
         replacement="            shown &= ~faces | ((crossed >= 1) & ~drop)",
         tests=[f"{T_CLEAR}::test_the_edge_guard_keeps_free_a_cell_whose_risky_sides_rays_"
                "crossed"]),
    dict(name="guard: the squares of sides facing free cells asked for too", file=GM,
         original="            shown &= ~faces | ((crossed >= GUARD_SQUARES) & ~drop)",
         replacement="            shown &= (crossed >= GUARD_SQUARES) & ~drop",
         tests=[f"{T_CLEAR}::test_the_edge_guard_keeps_free_a_cell_whose_risky_sides_rays_"
                "crossed"]),
    dict(name="guard: the squares show a drop's side", file=GM,
         original="            shown &= ~faces | ((crossed >= GUARD_SQUARES) & ~drop)",
         replacement="            shown &= ~faces | (crossed >= GUARD_SQUARES)",
         tests=[f"{T_CLEAR}::test_the_edge_guard_keeps_free_a_cell_whose_risky_sides_rays_"
                "crossed"]),
    dict(name="window: a wide rule crossed at the run's end", file=BK,
         original="                                for c2 in range(j + 1, e - 1):",
         replacement="                                for c2 in range(j, e):",
         tests=["tests/test_sim.py::test_every_target_is_met_on_the_short_runs"]),
    dict(name="window: a wide object's readings kept beside the plane", file=BK,
         original="    if n_gone and n_cand:",
         replacement="    if False:",
         tests=["tests/test_bay_window.py::test_a_wide_object_beside_the_plane_is_forgotten_"
                "a_pole_beside_it_is_kept"]),
    # ------------------------------------------------------------ the window's field of view
    dict(name="field of view not pulled back a cell", file=BK,
         original="            reach[j] = max(near - resolution, 0.0)",
         replacement="            reach[j] = near",
         tests=T_FOV),
    dict(name="field of view crosses at the farther reach", file=BK,
         original="                                  min(reach[j], reach[j - 1]))",
         replacement="                                  max(reach[j], reach[j - 1]))",
         tests=T_FOV),
    dict(name="field of view bridges an empty column", file=BK,
         original="                if n > 0 and (out[k, n - 1, 0] != 0.0 or out[k, n - 1, 1] != 0.0):",  # noqa: E501
         replacement="                if False:",
         tests=T_FOV),
    # ------------------------------------------------------------ session 13's hunt
    dict(name="occupancy: a floor at the obstacle threshold is occupied",
         file=GM,
         original="    occ = np.where((f > obstacle_mm) | (f <= -drop_mm), OCCUPIED, FREE)",
         replacement="    occ = np.where((f >= obstacle_mm) | (f <= -drop_mm), OCCUPIED, FREE)",
         tests=[EDGES
                + "test_a_floor_at_the_obstacle_threshold_is_free_as_the_fans_read_it"]),
    dict(name="comb bridge: the anti-diagonal pair forgotten",
         file=GM,
         original="               | (free[..., :-2, 2:] & free[..., 2:, :-2]))",
         replacement="               )",
         tests=[EDGES
                + "test_a_lone_unknown_cell_between_two_free_ones_is_bridged_along_every_pair"]),
    dict(name="edge guard: a gap between diagonal obstacles stays free",
         file=GM,
         original="               | (po[..., :-2, :-2] & po[..., 2:, 2:])"
                  " | (po[..., :-2, 2:] & po[..., 2:, :-2]))",
         replacement="               )",
         tests=[EDGES
                + "test_a_one_cell_gap_between_two_obstacles_is_never_free"]),
    dict(name="re-anchor: the window folded in at the new transform", file=MAPPER,
         original="        self.integrate()  # what the window holds, where it was seen (at the old"
                  " transform)\n        self.map_from_odom = transform\n",
         replacement="        self.map_from_odom = transform\n        self.integrate()  # what the"
                     " window holds, where it was seen (at the old transform)\n",
         tests=[EDGES
                + "test_the_window_is_folded_in_where_it_was_seen_before_a_jump_moves_the_map"]),
    dict(name="correct(): map_from_odom composed the wrong way round",
         file=MAPPER,
         original="        return self._set_map_from_odom(map_pose.compose(self.pose.inverse()))",
         replacement="        return self._set_map_from_odom(self.pose.inverse().compose(map_pose))",  # noqa: E501
         tests=[EDGES
                + "test_a_correction_puts_the_robot_where_the_localiser_says_wherever_odometry_is"]),  # noqa: E501
    dict(name="re-anchor: the jump measured at odom's origin", file=MAPPER,
         original="        jump = Pose2D.between(old_t.compose(self.pose), transform.compose(self.pose))",  # noqa: E501
         replacement="        jump = Pose2D.between(old_t, transform)",
         tests=[EDGES
                + "test_a_jump_is_measured_at_the_robot_not_at_odometrys_origin"]),
    dict(name="map server read: negate ignored", file=MAPSERVER,
         original="    p = img / 255.0 if negate else (255.0 - img) / 255.0",
         replacement="    p = (255.0 - img) / 255.0",
         tests=[EDGES
                + "test_a_negated_map_server_pair_reads_as_the_plain_one"]),
    dict(name="map server read: the configuration's resolution, not the pair's",
         file=MAPSERVER,
         original="    base.update(map_resolution=res)",
         replacement="    base.update()",
         tests=[EDGES
                + "test_a_map_server_pair_of_another_resolution_reads_at_its_own"]),
    dict(name="map server export: the extent's origin, not the box's",
         file=MAPSERVER,
         original="    return _save_pair(path, img, r, (box.x0 - 0.5 * r, box.y0 - 0.5 * r))",
         replacement="    return _save_pair(path, img, r, (g.x0 - 0.5 * r, g.y0 - 0.5 * r))",
         tests=[EDGES
                + "test_a_sub_box_exports_with_its_own_origin"]),
    dict(name="version-2 file: the origin's rows and columns swapped",
         file=MAPFILE,
         original='        scalars = {"x0": -0.5 * (cols - 1) * r, "y0": -0.5 * (rows - 1) * r}',
         replacement='        scalars = {"x0": -0.5 * (rows - 1) * r, "y0": -0.5 * (cols - 1) * r}',
         tests=[EDGES
                + "test_a_version_2_file_of_a_grid_longer_than_wide_loads"]),
    dict(name="from_state forgets the readings beyond the bound",
         file=GM,
         original="        m.outside = outside\n        return m",
         replacement="        return m",
         tests=[EDGES
                + "test_readings_beyond_the_bound_are_counted_through_a_file_and_a_merge"]),
    dict(name="merge: beyond the bound the largest source's count, not the sum",
         file=MERGE,
         original='"outside": int(sum(self.outside.values()))',
         replacement='"outside": int(max(self.outside.values(), default=0))',
         tests=[EDGES
                + "test_readings_beyond_the_bound_are_counted_through_a_file_and_a_merge"]),
    dict(name="merge: a recording's end tick truncated, not rounded",
         file=MERGE,
         original="    end_tick = int(round(finite_time(end) / STAMP_TICK))",
         replacement="    end_tick = int(finite_time(end) / STAMP_TICK)",
         tests=[EDGES
                + "test_the_newer_floor_wins_a_merge_when_it_was_read_at_the_recordings_last_scan"]),  # noqa: E501
    dict(name="wedge: the azimuth gap not wrapped", file=GM,
         original="        gap = abs(math.remainder(a - pa, 2.0 * math.pi))",
         replacement="        gap = abs(a - pa)",
         tests=[EDGES
                + "test_two_planes_either_side_of_the_yaws_wrap_fill_the_wedge_between_them"]),
    dict(name="omni with rays: the integration takes back what the fans cleared",
         file=GM,
         original='            overwrite = cfg.clearing == "window"',
         replacement="            overwrite = True",
         tests=[EDGES
                + "test_the_omni_maps_integration_keeps_what_the_fans_cleared"]),
    dict(name="merge_maps: every map under one source name", file=MERGE,
         original="        s = StampedMap.of(m, end, source=str(k))",
         replacement='        s = StampedMap.of(m, end, source="")',
         tests=[EDGES
                + "test_readings_beyond_the_bound_are_counted_through_a_file_and_a_merge"]),
    dict(name="a file's suffix put in place of another (save_map, the map-server pair)",
         file=ATOMIC,
         original="    return p.with_name(p.name + suffix)",
         replacement="    return p.with_suffix(suffix)",
         tests=[EDGES + "test_a_map_file_keeps_every_part_of_its_name",
                FILES + "test_map_server_stem_with_a_dot_keeps_its_name"]),
    dict(name="clear_older_than keeps a forgotten column's floor reach",
         file=BAY,
         original="        self.floor_reach[~(self.flags & K.FILLED).any(axis=0)] = 0",
         replacement="        pass",
         tests=[EDGES + "test_readings_the_window_forgets_by_age_take_their_floor_reach_with_them"]),  # noqa: E501
    dict(name="window: a scan's stamp tick truncated, not rounded",
         file=BAY,
         original="            tick = round((t - self.stamp_epoch) / LOCAL_STAMP_TICK)",
         replacement="            tick = math.floor((t - self.stamp_epoch) / LOCAL_STAMP_TICK)",
         tests=[EDGES + "test_a_scans_stamp_in_the_window_is_its_nearest_tick"]),
    dict(name="CellBox.around rounds half to even", file=TILES,
         original="        c0 = math.floor(xmin * inv + 0.5)\n        c1 = math.floor(xmax * inv + 0.5)\n"  # noqa: E501
                  "        r0 = math.floor(ymin * inv + 0.5)\n        r1 = math.floor(ymax * inv + 0.5)",  # noqa: E501
         replacement="        c0 = round(xmin * inv)\n        c1 = round(xmax * inv)\n"
                     "        r0 = round(ymin * inv)\n        r1 = round(ymax * inv)",
         tests=[EDGES + "test_a_box_around_positions_holds_the_cells_that_hold_them"]),
    dict(name="batch: a map put on the time base of its first scan", file=BATCH,
         original="                piece = StampedMap.of(res.state, res.end, source=res.recording.path)",  # noqa: E501
         replacement="                piece = StampedMap.of(res.state, res.start, source=res.recording.path)",  # noqa: E501
         tests=["tests/test_batch.py::"
                "test_where_two_recordings_saw_the_same_cells_the_later_ones_floor_wins"]),
    # ------------------------------------------------------------ time stamps, hours in
    dict(name="an obstacle's age taken without the stamps' wrap", file=KK,
         original="        if v != UNKNOWN_MM and (np.uint16(stamp_value - stamp[row, col])\n"
                  "                                <= memory_ticks):",
         replacement="        if v != UNKNOWN_MM and (int(stamp_value) - int(stamp[row, col])\n"
                     "                                <= memory_ticks):",
         tests=["tests/test_clearing.py::"
                "test_an_obstacle_left_is_freed_after_its_memory_across_the_stamps_wrap"]),
    dict(name="stamp ticks saturate instead of wrapping",
         file=COMMON,
         original="    return _TICKS[int(round(finite_time(stamp) / STAMP_TICK)) % STAMP_WRAP]",
         replacement="    return _TICKS[min(int(round(finite_time(stamp) / STAMP_TICK)),"
                     " STAMP_WRAP - 1)]",
         tests=["tests/test_drive.py::test_a_clock_started_hours_ago_maps_as_one_started_at_zero"]),
    dict(name="a Unix clock held in float32", file=COMMON,
         original="    return _TICKS[int(round(finite_time(stamp) / STAMP_TICK)) % STAMP_WRAP]",
         replacement="    return _TICKS[int(round(float(np.float32(finite_time(stamp)))"
                     " / STAMP_TICK)) % STAMP_WRAP]",
         tests=["tests/test_drive.py::test_a_clock_started_hours_ago_maps_as_one_started_at_zero"]),
    # ------------------------------------------------ replay of bags as real stacks record
    dict(name="replay takes the chain's last transform for the odometry", file=BAG,
         original="            for k, (_p, c) in enumerate(chain):",
         replacement="            for k, (_p, c) in enumerate(chain[-1:]):",
         tests=[OUTSIDER + "test_tf_chain_through_base_footprint"]),
    dict(name="an empty odometry topic does not fall back to /tf", file=BAG,
         original="    if odom_t:\n        rep.odometry_from = odom_topic\n    else:",
         replacement="    if odom_t or odom_topic in conns:\n"
                     "        rep.odometry_from = odom_topic\n    else:",
         tests=[OUTSIDER + "test_empty_odom_topic_with_tf"]),
    dict(name="unstamped motor angles kept as they are", file=BAG,
         original="    if not zero and max(stamps) >= lo - 1.0 and min(stamps) <= hi + 1.0:",
         replacement="    if True:",
         tests=[OUTSIDER + "test_unstamped_joint_states_are_timed_by_receipt"]),
    dict(name="a time_increment of 0 kept", file=BAG,
         original="        return scan_time * abs(float(ainc)) / (2.0 * math.pi)",
         replacement="        return 0.0",
         tests=[OUTSIDER + "test_time_increment_zero_is_timed_from_scan_time"]),
    dict(name="the odometry chain ends at base_link whatever --base-frame says", file=BAG,
         original='        chain = tf.chain("odom", base_frame)',
         replacement='        chain = tf.chain("odom", "base_link")',
         tests=[OUTSIDER + "test_the_robots_frame_on_tf_can_be_named"]),
    dict(name="a joint's wrap interpolated through pi", file=BAG,
         original="        jv = _unwrap_turns(jv)",
         replacement="        pass",
         tests=[OUTSIDER2 + "test_motor_positions_wrapped_to_0_2pi"]),
    dict(name="a continuous joint's angles left turns away from (-pi, pi]", file=BAG,
         original="        if k:\n            motors[n] -= 2.0 * math.pi * k",
         replacement="        if False:\n            motors[n] -= 2.0 * math.pi * k",
         tests=[OUTSIDER2 + "test_continuous_motor_after_two_turns_is_not_called_degrees"]),
    dict(name="a bag in degrees not said", file=BAG,
         original="    if rate > MAX_MOTOR_RATE:",
         replacement="    if False:",
         tests=[OUTSIDER2 + "test_motor_in_degrees_warns_for_every_bag"]),
    dict(name="unstamped motor angles less the scans' delay from their first beam", file=BAG,
         original="    scan_ends = [_last_beam(rec) for rec in scans]",
         replacement="    scan_ends = [rec[0] for rec in scans]",
         tests=[OUTSIDER2 + "test_joint_clock_far_off_with_true_receive_times"]),
    dict(name="per-message compressed MCAP read by the fast path", file=BAG,
         original="        return None  # rosbag2 compressed every message: rosbags decompresses "
                  "them",
         replacement="        pass",
         tests=[OUTSIDER2 + "test_mcap_with_per_message_compression"]),
    dict(name="scans stamped at their last beam not said", file=BAG,
         original="    if span > 0.0 and 0.0 <= early < 0.5 * span:",
         replacement="    if False:",
         tests=[OUTSIDER2 + "test_scans_stamped_at_the_last_beam"]),
    dict(name="a motor clock off the laser's not said", file=BAG,
         original="    if jd < -CLOCK_TOLERANCE:",
         replacement="    if False:",
         tests=[OUTSIDER2 + "test_joint_clock_offset_from_the_laser"]),
    dict(name="a motor clock behind the laser's not said", file=BAG,
         original="    elif gap > CLOCK_TOLERANCE:",
         replacement="    elif False:",
         tests=[OUTSIDER2 + "test_joint_clock_offset_from_the_laser"]),
    dict(name="a laser's late scans taken for a motor clock off", file=BAG,
         original="    elif gap > CLOCK_TOLERANCE:",
         replacement="    elif abs(gap) > CLOCK_TOLERANCE:",
         tests=[OUTSIDER2 + "test_a_laser_whose_scans_arrive_late_is_no_motor_clock_offset"]),
    dict(name="live view: a scan's messages at its first beam's stamp", file=PUBLISHER,
         original="        stamp = self.last_stamp = _last_beam(scan)",
         replacement="        stamp = self.last_stamp = scan.stamp",
         tests=[OUTPUTS + "test_pose_is_the_pose_at_its_stamp"]),
    dict(name="live view: base_link on the floor in map", file=MESSAGES,
         original='"odom", "base_link", (o.x, o.y, base_height)',
         replacement='"odom", "base_link", (o.x, o.y, 0.0)',
         tests=[OUTPUTS + "test_floor_layer_matches_the_points_in_map"]),
    dict(name="the mount is not checked against /tf", file=BAG,
         original="    if mount is not None and frame_id:",
         replacement="    if False:",
         tests=[OUTSIDER + "test_mount_disagreeing_with_tf_static_is_a_warning"]),
    dict(name="map server write: percentages not thresholded (only 100 occupied)",
         file=MAPSERVER,
         original="    img[occ >= round(100 * OCCUPIED_THRESH)] = 0",
         replacement="    img[occ == 100] = 0",
         tests=[FILES + "test_write_map_server_thresholds_percentages_as_map_saver_does"]),
    dict(name="a pair's first file renamed into place before the second is written",
         file=ATOMIC,
         original="                raise\n        for tmp, (path, _) in zip(tmps, files, "
                  "strict=True):\n            os.replace(tmp, path)\n",
         replacement="                raise\n            os.replace(tmp, path)\n",
         tests=[FILES + "test_map_server_pair_is_whole_when_the_yaml_write_fails"]),
    dict(name="map server read: every whitespace byte after the maxval skipped",
         file=MAPSERVER,
         original="    return fields[0], fields[1], fields[2], i + 1",
         replacement="    while i < n and raw[i] in b\" \\t\\r\\n\\v\\f\":\n        i += 1\n"
                     "    return fields[0], fields[1], fields[2], i",
         tests=[FILES + "test_read_map_server_first_pixel_of_whitespace_value"]),
    dict(name="map server read: the origin's yaw ignored", file=MAPSERVER,
         original="    if oyaw != 0.0:",
         replacement="    if False:",
         tests=[FILES + "test_read_map_server_rotated_origin_is_not_silently_ignored"]),
    dict(name="load_map: the archive's member count not checked", file=MAPFILE,
         original="    if listed is not None and listed != len(data):",
         replacement="    if False:",
         tests=[FILES + "test_map_file_every_flipped_byte"]),
    dict(name="live odometry: a silent stream's pose held however old", file=LIVE,
         original="        if t > newest + self.hold:",
         replacement="        if False:",
         tests=[LIVE_T + "test_library_sender_stopping_while_the_robot_drives"]),
    dict(name="live odometry: before the first sample, the first pose", file=LIVE,
         original="        if not self._times or t < self._times[0]:",
         replacement="        if not self._times:",
         tests=[LIVE_T + "test_library_sender_starting_2s_late_does_not_map_scans_at_the_origin"]),
    dict(name="live odometry: a host-clock stream never re-timed", file=LIVE,
         original="            self._retime(target, err)",
         replacement="            pass",
         tests=[LIVE_T + "test_host_clock_5s_ahead_is_warned"]),
    dict(name="run_live maps a scan without a pose at the origin", file=LIVE,
         original="            first, last = odom(scan.stamp), odom(t_last)",
         replacement="            first, last = (odom(scan.stamp) or Pose2D(), "
                     "odom(t_last) or Pose2D())",
         tests=[LIVE_T + "test_library_sender_starting_2s_late_does_not_map_scans_at_the_origin"]),
    dict(name="live odometry: a delayed stream taken for a clock behind", file=LIVE,
         original="        behind = max(self.wait, self.hold, CLOCK_TOLERANCE)",
         replacement="        behind = CLOCK_TOLERANCE",
         tests=[ODO_T + "test_a_synchronised_but_delayed_stream_is_not_re_timed"]),
    dict(name="live odometry: no hysteresis at the clock threshold", file=LIVE,
         original="        if err > CLOCK_TOLERANCE or (self.shift > 0.0 and err > 0.5 * CLOCK_TOLERANCE):",  # noqa: E501
         replacement="        if err > CLOCK_TOLERANCE:",
         tests=[ODO_T + "test_the_shift_does_not_flicker_at_the_threshold"]),
    dict(name="live odometry: the run clock checked only for the rig", file=LIVE,
         original="        if self._times:\n            self._check_run(t)\n",
         replacement="",
         tests=[ODO_T + "test_host_time_sent_on_the_run_clock_is_re_timed_from_the_mapping_loop"]),
    dict(name="live odometry: a log's track checked against the host clock", file=LIVE,
         original="            if received is not None and self.clock == \"host\":",
         replacement="            received = time.time() if received is None else received\n"
                     "            if self.clock == \"host\":",
         tests=[ODO_T + "test_a_track_fed_without_arrival_times_is_taken_as_it_is"]),
    dict(name="Hokuyo: the sensor clock's drift not followed", file=HOKUYO,
         original="            return t + self._follow_host(t), step, \"ok\"",
         replacement="            return t, step, \"ok\"",
         tests=[WRAPS + "test_hokuyo_stamps_stay_on_host_time_for_hours"]),
    dict(name="Hokuyo: a long idle's wraps not counted", file=HOKUYO,
         original="            step = delta + max(0, round((elapsed_ms - delta) / _WRAP)) * _WRAP",
         replacement="            step = delta",
         tests=[WRAPS + "test_hokuyo_a_long_idle_between_streams_is_no_clock_jump"]),
    dict(name="Hokuyo: an emulator off real time slewed as drift", file=HOKUYO,
         original="            self._off_real_time = True\n            return 0.0",
         replacement="            pass",
         tests=["tests/test_hokuyo.py::test_ten_minutes_of_clean_stream"]),
    dict(name="MCAP /tf: parent and child swapped", file="src/baywindow/ros.py",
         original="            header=_header(stamp, parent), child_frame_id=child,",
         replacement="            header=_header(stamp, child), child_frame_id=parent,",
         tests=[OUTPUTS + "test_record_mcap_channels_and_frames"]),
    dict(name="point clouds: any field name", file="src/baywindow/io/pointcloud.py",
         original="    if field in (\"x\", \"y\", \"z\"):",
         replacement="    if False:",
         tests=[FILES + "test_pcd_rejects_field_names_that_break_the_header"]),
    # ------------------------------------------------------------ a live run that ends early
    dict(name="live: a recorded scan mapped as it came, not as the bag holds it", file=LIVE,
         original="                    scan, _t0, _t1, first, last = ros_roundtrip(scan, first, "
                  "last)",
         replacement="                    pass",
         tests=[SURVIVES + "test_a_recorded_drive_replays_to_the_same_maps_bit_for_bit"]),
    dict(name="live: should_stop never asked", file=LIVE,
         original="            if should_stop is not None and should_stop():\n"
                  "                break",
         replacement="            pass",
         tests=[SURVIVES + "test_should_stop_ends_the_run_after_the_scan_and_integrates"]),
    dict(name="run: a mid-run failure writes no maps", file=CLI,
         original="    if failure is not None and mapper.scans == 0:",
         replacement="    if failure is not None:",
         tests=[SURVIVES + "test_the_cli_writes_the_maps_when_the_sensor_fails_mid_run"]),
    dict(name="run: a failure's maps miss the window's last readings", file=CLI,
         original="        mapper.integrate()  # run_live's last integration, which the failure "
                  "skipped",
         replacement="        pass",
         tests=[SURVIVES + "test_the_cli_writes_the_maps_when_the_sensor_fails_mid_run"]),
    dict(name="run: the first signal aborts", file=CLI,
         original="            if self.signal_name is not None:\n                if self.busy:",
         replacement="            if True:\n                if self.busy:",
         tests=[SURVIVES + "test_a_signal_stops_the_run_and_the_maps_are_written"]),
    dict(name="run: checkpoints never due", file=CLI,
         original="        if stamp < self._next or (self._thread is not None",
         replacement="        if True or (self._thread is not None",
         tests=[SURVIVES + "test_checkpoints_are_written_while_the_run_maps"]),
    dict(name="run: a second signal cuts the Mapper's call in two", file=CLI,
         original="                if self.busy:\n                    self.deferred = True\n"
                  "                    return\n",
         replacement="",
         tests=[SURVIVES + "test_a_second_signal_inside_the_mappers_call_aborts_only_after_it"]),
    dict(name="run: the maps lost with a folder removed while mapping", file=CLI,
         original="        out.mkdir(parents=True, exist_ok=True)\n"
                  "        written = _write_outputs(",
         replacement="        written = _write_outputs(",
         tests=["tests/test_outsider_longrun.py::test_output_folder_removed_during_run[0]"]),
    dict(name="live view: a large map's grids every second", file=PUBLISHER,
         original="            if self.map_cells is not None and cells:",
         replacement="            if False:",
         tests=["tests/test_live_view.py::"
                "test_a_large_maps_grids_come_less_often_and_are_still_the_maps"]),
]

#: numba caches a kernel next to its source, and one compiled into another file's kernel is
#: not re-checked when its own file changes: a mutant clears its file's caches and those of
#: its ``also`` files, before and after it runs.
PYTEST_FLAGS = ["-x", "-q", "-p", "no:cacheprovider", "-p", "mutation_profile",
                "-m", "not twin", "-k", "not matches_reference"]


@dataclass
class Outcome:
    name: str
    file: str
    tests: list[str]
    result: str  # killed, survived, not found, error, timeout
    seconds: float
    detail: str = ""


def check_snippets(mutants: list[dict]) -> list[Outcome]:
    """The mutants whose snippet is not found exactly once (they cannot be tried)."""
    bad = []
    for m in mutants:
        text = (ROOT / m["file"]).read_text(encoding="utf-8")
        count = text.count(m["original"])
        if count != 1:
            bad.append(Outcome(m["name"], m["file"], m["tests"], "not found", 0.0,
                               f"snippet found {count} times"))
    return bad


def scratch_copy(dest: Path) -> None:
    """Copy the repository's files (tracked, and untracked but not ignored) to ``dest``."""
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard",
                            "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    for rel in filter(None, files.decode().split("\0")):
        src = ROOT / rel
        if not src.is_file():
            continue  # deleted in the work tree
        out = dest / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, out)


def clear_caches(copy: Path, m: dict) -> None:
    for file in [m["file"], *m.get("also", [])]:
        for p in (copy / Path(file).parent / "__pycache__").glob(Path(file).stem + ".*"):
            p.unlink()  # numba's .nbi / .nbc and Python's .pyc


def environment(copy: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    # the copy's package before the installed one, and the hypothesis profile's plugin
    env["PYTHONPATH"] = os.pathsep.join([str(copy / "src"), str(copy / "benchmarks")])
    env["HYPOTHESIS_PROFILE"] = "mutation"
    env["NUMBA_NUM_THREADS"] = "1"
    return env


def check_import(copy: Path) -> None:
    out = subprocess.run([sys.executable, "-c", "import baywindow; print(baywindow.__file__)"],
                         cwd=copy, env=environment(copy), capture_output=True, text=True)
    where = Path(out.stdout.strip()).resolve()
    if copy.resolve() not in where.parents:
        raise SystemExit(f"the scratch copy {copy} imports baywindow from {where}: "
                         "mutants would not be tried")


def try_mutant(copy: Path, m: dict, timeout: float) -> Outcome:
    path = copy / m["file"]
    text = path.read_text(encoding="utf-8")
    t0 = time.perf_counter()
    mutated = text.replace(m["original"], m["replacement"], 1)
    try:  # a mutant that does not compile would be "killed" by any test that imports it
        compile(mutated, str(path), "exec")
    except SyntaxError as exc:
        return Outcome(m["name"], m["file"], m["tests"], "error", 0.0,
                       f"the mutant does not compile: {exc.msg} (line {exc.lineno})")
    try:
        path.write_text(mutated, encoding="utf-8")
        clear_caches(copy, m)
        try:
            run = subprocess.run([sys.executable, "-m", "pytest", *PYTEST_FLAGS, *m["tests"]],
                                 cwd=copy, env=environment(copy), capture_output=True,
                                 text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return Outcome(m["name"], m["file"], m["tests"], "timeout",
                           time.perf_counter() - t0, f"tests still running after {timeout} s")
    finally:
        path.write_text(text, encoding="utf-8")
        clear_caches(copy, m)
    last = (run.stdout.strip().splitlines() or [""])[-1]
    dt = time.perf_counter() - t0
    if run.returncode == 0:
        return Outcome(m["name"], m["file"], m["tests"], "survived", dt, last)
    if run.returncode == 1:
        failed = next((ln.split(" ")[1] for ln in run.stdout.splitlines()
                       if ln.startswith("FAILED ")), "")
        return Outcome(m["name"], m["file"], m["tests"], "killed", dt, failed or last)
    return Outcome(m["name"], m["file"], m["tests"], "error", dt,
                   f"pytest exit {run.returncode}: {last}")


def run_all(mutants: list[dict], jobs: int, timeout: float) -> list[Outcome]:
    todo: queue.Queue = queue.Queue()
    for m in mutants:
        todo.put(m)
    results: list[Outcome] = []
    lock = threading.Lock()
    with tempfile.TemporaryDirectory(prefix="baywindow-mutants-") as tmp:
        copies = []
        for w in range(jobs):
            copy = Path(tmp) / f"copy{w}"
            scratch_copy(copy)
            check_import(copy)
            copies.append(copy)

        def worker(copy: Path) -> None:
            while True:
                try:
                    m = todo.get_nowait()
                except queue.Empty:
                    return
                out = try_mutant(copy, m, timeout)
                with lock:
                    results.append(out)
                    print(f"{out.result:>9}  {out.seconds:6.1f} s  {out.name}", flush=True)

        threads = [threading.Thread(target=worker, args=(c,)) for c in copies]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    order = {m["name"]: i for i, m in enumerate(mutants)}
    return sorted(results, key=lambda o: order[o.name])


def table(outcomes: list[Outcome], wall: float, jobs: int) -> str:
    killed = sum(o.result in ("killed", "timeout") for o in outcomes)
    lines = [f"{killed} of {len(outcomes)} mutants killed by a behaviour test "
             f"({jobs} jobs, {wall / 60:.1f} min wall clock; twin comparisons deselected).", "",
             "| mutant | file | result | s | killed by / detail |", "|---|---|---|---|---|"]
    for o in outcomes:
        detail = o.detail.replace("|", "\\|")
        lines.append(f"| {o.name} | `{Path(o.file).name}` | {o.result} | {o.seconds:.0f} "
                     f"| {detail} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2, help="mutants tried at once [2]")
    ap.add_argument("--only", nargs="*", help="only the mutants whose name contains one of these")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant [300]")
    ap.add_argument("--markdown", type=Path, help="also write the table to this file")
    args = ap.parse_args()
    names = [m["name"] for m in MUTANTS]
    if len(set(names)) != len(names):
        raise SystemExit("two mutants share a name")
    mutants = [m for m in MUTANTS
               if not args.only or any(s in m["name"] for s in args.only)]
    t0 = time.perf_counter()
    missing = check_snippets(mutants)
    lost = {o.name for o in missing}
    outcomes = missing + run_all([m for m in mutants if m["name"] not in lost],
                                 max(1, args.jobs), args.timeout)
    order = {m["name"]: i for i, m in enumerate(mutants)}
    outcomes.sort(key=lambda o: order[o.name])
    text = table(outcomes, time.perf_counter() - t0, args.jobs)
    print()
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n", encoding="utf-8")
    bad = [o for o in outcomes if o.result not in ("killed", "timeout")]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
