# The liquid engine's Varela (models/varela.lqa) on the observables, run length and seeds of
# models/experiments/varela-spheres-seeds.yaml, to compare the two engines (docs/spheres.md,
# "Varela's chemistry with disc links"). Run from the repository root:
#   lqa sweep models/experiments/varela-spheres-liquid.yaml
model: models/varela.lqa
time: 40
seeds: 32
window: [20, 40]
summary: [final(L), final(bonds)]
out: runs/varela-spheres-liquid
