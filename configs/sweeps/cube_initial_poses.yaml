# Does the tuned cube (configs/cube.yaml) bring ODIN inside from every initial pose within
# 3 m of the reference's start and 30 deg of level?  1,000 random initial poses, 65 s each.
#   regiontrack sweep configs/sweeps/cube_initial_poses.yaml --out results/sweeps/cube_initial_poses
# Only the initial state changes, so all runs share one compiled library (x0 is an input of the
# compiled rollout) and go through it in batches.
name: cube_initial_poses
description: "configs/cube.yaml from 1,000 initial poses: positions within +-3 m of eta_o(0) = (5, -1, 3), angles within +-30 deg"
base: ../cube.yaml
seed: 2026
runs: 1000
random:
  initial_state.eta:                  # x, y, z (m), phi, theta, psi (rad)
    uniform:
      low:  [2.0, -4.0, 0.0, -0.5235987756, -0.5235987756, -0.5235987756]
      high: [8.0,  2.0, 6.0,  0.5235987756,  0.5235987756,  0.5235987756]
