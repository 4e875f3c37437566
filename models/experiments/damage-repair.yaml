# Membrane damage and repair: from 120 s on, every 30 s, the three links nearest the catalyst are
# taken out ("break the membrane"). run.json's 'recovery' gives, for each damage, whether the
# enclosure broke and how long until the catalyst was enclosed again; summary.csv's
# mean_recovery_time averages the mended breaks of a run.
model: models/varela.lqa
time: 250
seeds: [1, 2, 3, 4, 5, 6]
window: [100, 250]
events:
  - 'at 120 every 30: remove 3 L nearest K'
out: runs/damage-repair
