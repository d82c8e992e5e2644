# The robustness map of `make sweep` (README, "Robustness map"): `imcic sweep --profile realistic
# --grid examples/sweep_robustness.yaml --out results/sweep`. 4 laws x 7 payloads x 3 encoders
# x 3 delays x 4 model errors = 1,008 runs of the 20 s task (bench_sweep's "1,000-run map"), each
# from the `realistic` profile (its
# F/T sensor, 0.1 N noise and 1/8 N resolution, and its tuned gains), with these swept:
imcic_controller:
  law: [db_ic, pb_ic, im_ic, imc_tde]
imcic_sim:
  payload_mass: [0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0]  # kg at the tip, unknown to the controller
together:
  # the model error: the controller's link masses (1 - e) x the plant's 11.17 / 6.82 kg for
  # e = 0, 10 % (the scenario's 10.05 / 6.14 kg), 20 %, 30 % (the table's model_mass_error_pct),
  # and the TDE gain set for that model as the tuning rule sets it (tuning.py: 0.95 x the stable
  # limit the controller computes from its model; 2.485 kg at 10 %): the controller refuses a
  # gain above its model's limit, for every law
  - imcic_controller:
      model.link_masses: [[11.17, 6.82], [10.05, 6.14], [8.936, 5.456], [7.819, 4.774]]
      tde.mbar: [[2.761, 2.761], [2.485, 2.485], [2.208, 2.208], [1.932, 1.932]]
  # encoders: ideal (with the true velocity), 20 bit and 17 bit (velocity by differencing)
  - imcic_sim:
      sensors.encoder_resolution: [0, 1048576, 131072]
      sensors.velocity: [ideal, difference, difference]
  # the command reaches the drives 0, 1 or 2 periods after the state it answers
  - imcic_sim:
      actuator.delay_steps: [0, 1, 2]
