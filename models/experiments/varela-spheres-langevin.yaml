# Does inertia explain why disc links close around the catalyst sooner than the liquid's square links?
# models/varela-spheres.lqa with `dynamics langevin` (models/experiments/varela-spheres-langevin.lqa: the
# same D's and damping 0.5, so velocities keep half their value after a second, as in the liquid
# engine), 16 seeds, the observables of models/experiments/varela-spheres-seeds.yaml.
# docs/spheres.md, "Varela's chemistry with disc links". From the repository root:
#   lqa sweep models/experiments/varela-spheres-langevin.yaml --workers 1
model: models/experiments/varela-spheres-langevin.lqa
time: 40
seeds: 16
window: [20, 40]
summary: [final(L), final(bonds)]
out: runs/varela-spheres-langevin
