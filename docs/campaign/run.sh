#!/usr/bin/env bash
# The campaign of docs/campaign.md: the paper scene, 50 samples per supervisor, the same
# samples (same seed) for all four sets: plain and augmented, as the scene is (no observer)
# and with the momentum observer. Run from the repository root; ~10 min on 2 cores.
set -euo pipefail
VARY=(
  --vary 'obstacles[0].motion.velocity[1]=uniform(0.05,0.3)'   # ball speed [m/s] (paper: 0.1)
  --vary 'obstacles[0].motion.start[2]=uniform(0.38,0.47)'     # ball height [m] (0.423)
  --vary 'obstacles[0].radius=uniform(0.15,0.25)'              # ball radius [m] (0.2)
  --vary 'plant.mass_scale=uniform(0.8,1.2)'                   # plant mass error (1.0)
)
for sup in plain augmented; do
  invqp sweep scenes/paper_lwr4.toml --samples 50 --seed 2026 --supervisor "$sup" \
    "${VARY[@]}" --workers 2 --out "docs/campaign/$sup"
  # the same samples with a momentum observer (a constant "variation": choice of one value)
  invqp sweep scenes/paper_lwr4.toml --samples 50 --seed 2026 --supervisor "$sup" \
    "${VARY[@]}" --vary 'supervisor.observer=choice(momentum)' --workers 2 \
    --out "docs/campaign/${sup}_momentum"
done
