# Is it the physics or the chemistry's timing that makes Varela's closure depend on dt, and is
# there a cheaper cure than dt 1/120? Both at dt 1/60, the same 64 seeds as dt-convergence.yaml:
#   substeps 2:     the physics (contacts, springs, kicks) at 1/120, reactions looked for per 1/60;
#   iterations 20:  twice the solver iterations, the step unchanged.
# Compare: python benchmarks/dt_convergence.py table runs/dt-convergence runs/dt-method
# Run from the repository root:  lqa sweep models/experiments/dt-method.yaml
model: models/varela.lqa
time: 300
seeds: 64
window: [100, 300]
set:
  world.dt: 1/60
zip:
  world.substeps: [2, 1]
  world.iterations: [10, 20]
out: runs/dt-method
