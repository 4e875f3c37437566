# Varela's chemistry with disc links (models/varela-spheres.lqa, world spheres) over 32 seeds, to set
# beside the liquid engine's statistics on the same observables (models/experiments/varela-spheres-liquid.yaml:
# the same run length, window and summaries). docs/spheres.md, "Varela's chemistry with disc links".
# Run from the repository root:  lqa sweep models/experiments/varela-spheres-seeds.yaml --workers 1
# 40 s a run because a disc run costs about 0.75 s of cpu per simulated second (61 sub-steps a step,
# set by the substrate's D = 9.37): 32 runs are 16 min of cpu, about an hour of wall-clock on the shared 2-core machine at its load.
model: models/varela-spheres.lqa
time: 40
seeds: 32
window: [20, 40]
summary: [final(L), final(bonds)]
out: runs/varela-spheres-seeds
