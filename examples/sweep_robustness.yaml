# The robustness map of `make sweep` (docs/sweep.md): `imcic sweep --profile realistic
# --grid examples/sweep_robustness.yaml --out results/sweep`. 5 laws x 7 payloads x 4 model errors
# x 3 encoders x 3 delays = 1,260 runs of the 20 s task (bench_sweep's map), each from the
# `realistic` profile (its F/T sensor, 0.1 N noise and 1/8 N resolution, and its tuned gains), with
# these swept:
together:
  # the four laws of the paper, and the proposed law with the observer estimate
  # (core/profiles.py, realistic variant `imc_tde_observer`: tde.observer_cutoff 1 rad/s,
  # tde.imc_cutoff 400 rad/s; its tde.delay_steps and tde.velocity_model follow the delay and the
  # encoder below, as the variant is matched to its arm). Its tde.mbar is the model error's below,
  # the published law's (the grid has one tde.mbar per model error), not the variant's tuned 3.5 kg
  # (checked: at 6 kg payload and 10 % model error, contact lost 0.05 s against 0.02 s, contact
  # sigma_true within 0.4 N of it)
  - imcic_controller:
      law: [db_ic, pb_ic, im_ic, imc_tde, imc_tde]
      tde.estimator: [paper, paper, paper, paper, observer]
      tde.observer_cutoff: [0.0, 0.0, 0.0, 0.0, 1.0]
      tde.imc_cutoff: [0.0, 0.0, 0.0, 0.0, 400.0]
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
    imcic_controller:
      tde.velocity_model: [sampled, difference, difference]
  # the command reaches the drives 0, 1 or 2 periods after the state it answers
  - imcic_sim:
      actuator.delay_steps: [0, 1, 2]
    imcic_controller:
      tde.delay_steps: [0, 1, 2]
imcic_sim:
  payload_mass: [0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0]  # kg at the tip, unknown to the controller
