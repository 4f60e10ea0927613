#!/usr/bin/env bash
# Train the shipped CAN modules with the project's trainer (reproduce them).
#   tools/train_modules.sh base        the two base modules (point_mass_base, articulated_base)
#   tools/train_modules.sh attributes  the eight attribute modules, on the shipped bases
#   tools/train_modules.sh NAME...     only those modules (e.g. point_mass_obstacle)
#   tools/train_modules.sh --print NAME...   print each module's trainer command, train nothing
#   tools/train_modules.sh --ship NAME...    also replace the shipped files with the new run
#   tools/train_modules.sh --ray NAME...     the same runs as Ray tasks, at once (local Ray: one
#                                      per core); --address HEAD:PORT runs them on that Ray
#                                      cluster (python -m can_bringup.fanout; README "More
#                                      than one machine"); with --ship as above
# Each run writes runs/<name>/ (module, progress.csv, training.png, resumable state) and prints
# how it compares with the shipped can_policy/models/<name> (tools/compare_module.py); only
# --ship copies it over can_policy/models/<name>.{safetensors,json} and its log and plot to
# can_policy/models/logs/<name>/. Run it inside the environment: ./can-env tools/train_modules.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
models=can_policy/models

# name | task | extra trainer arguments (the paper's PPO defaults otherwise: Adam, lr 1e-4,
# minibatch 256, 20 epochs per iteration; curriculum Algorithm 1).
# Attribute modules: task ROBOT:reach+KIND on the frozen shipped ROBOT_base, reward R_0 + R_i.
# Per attribute (the curriculum threshold is on the episode reward R_0 + R_i; a success is +1).
# Every attribute module clips a_{i-1} to the actuator limits before it reads it and adds its
# compensation (TrainConfig.clip_upstream, since 0.2): the shipped bases ask for more than the
# actuators give on 50-68 % of the steps (median |a_0| 1.4-1.9x the limit), and without the
# clip a compensation smaller than the excess changed nothing (0.1's modules; docs/results.md).
# All four use --action-scale 3 --log-std-init -1.1 but the force module (the compensation's
# mean may reach 3x the default, its initial std stays ~1, as the default's).
#   obstacle: threshold 0.5. can_sim's random level orders the obstacle's difficulty since 0.2
#     (level 0: a still obstacle 0.45 m beside the path; level 1: the whole range). With 0.8
#     the curriculum stalled at level 0.92 (point mass, 1.5M env steps; runs/trial/): at high
#     levels a queue mean of 0.8 means under 0.7 contact steps per episode. Before 0.2 the
#     level put the obstacle across the path at level 0 and Algorithm 1 stalled at 0.05-0.12
#     with any threshold, so 0.1's obstacle modules trained without a curriculum.
#     Articulated: the curriculum stalls at level 0.45 (the base alone scores -0.9 there); with
#     threshold -1.0 / -2.0 it reaches 0.77 in 3M, and the module then succeeds in 93 / 94 % at
#     level 1.0 with 2097 / 2219 contact steps (base alone 100 %, 1827): still no better than
#     the base, so the shipped one keeps the common rule (runs/stalled/0.2_articulated_*).
#   door: threshold 0.5 (a door-contact step costs 0.01 and the base pushes on the closed panel
#     while it waits; with 0.8 the curriculum stalled at level 0.37, articulated, 0.1).
#   speed_limit: threshold 0.5 (far targets cannot be reached in the time limit under L(t)
#     without some excess, so the queue mean stays below 0.8 at high levels: with 0.8 the
#     curriculum stalled at 0.92 (point mass) and 0.77 (articulated) after 3M env steps, 0.1).
#   force: the paper's 0.8 (force has no reward term: 0.8 is a success rate).
# Obstacle, door and speed limit train on for 500 iterations (1M env steps) at the terminal
# level: 100 left the point-mass modules trading success for fewer violations (obstacle 89 %
# success with 118 / 12 contact steps / episodes, speed limit 91 %, door 74 %; 100 episodes),
# 500 gave 93 %, 88 %, 88 %. (The shipped point-mass runs reached 100 first and were resumed
# with 500: --resume restarts that count, so they trained 500 more iterations at level 1.0.)
# Training on to 5M env steps made the point-mass obstacle module worse (86 % success, 158 / 11
# contact steps / episodes; runs/stalled/0.2_point_mass_obstacle_5M_budget_stopped), so every
# attribute module keeps the same rule rather than a stopping point picked per module.
# The terminal-level evaluation measures the violations either way (docs/results.md).
# Since 0.3 (issue 12) every attribute module is gated (TrainConfig.gate: a_i = clip(a_{i-1}) +
# w_i g_i(s_i) a^c_i, g_i from the module's own S_i, can_policy/gate.py) and trained with a
# timeout penalty of -1 (--timeout-penalty -1.0: with gamma 0.99 a reach at step ~80 is worth
# ~0.45 and a contact step -0.3, so without it the 0.2 modules learned to wait out the episode;
# every 0.2 obstacle-module failure was a timeout). The curriculum still reads the paper's
# R_0 + R_i.
# Door and speed limit add --violation-penalty -0.3 (TrainConfig.violation_penalty): the paper's
# door term is -0.01 a step and a small speed excess costs -0.3 * excess, so the first 0.3 runs
# without it reached 85 % / 99 % of their targets but only 28 % / 82 % cleanly (200 episodes,
# evaluation seed 1): pushing on the closed panel or a 1 % excess was nearly free.
# point_mass_obstacle: --violation-penalty -0.3 too (each contact step then costs 0.6) and 2500
# iterations at level 1 (the 20-minute budget allows it): on the tuning seed the 500-iteration
# run without the penalty got 79.5 % clean, 83.5 % with it (runs/trial/, docs/results.md);
# shaping (--shaping 0.3), a wider gate (--gate-range 0.6 0.15), a look-ahead gate
# (--gate-range 0.45 0.1 0.5), lr 3e-4 with 64 envs: no better.
# Since 0.4 it times out at -3 instead of -1: the 0.3 module's failures
# on the tuning seed were mostly timeouts without contact (10 % of 400 episodes, ending 0.39 m
# from the target and 0.12 m from the obstacle: held behind it, base and compensation in
# balance), and with -1 waiting out the episode costs less than a few contact steps. Tuning
# seed, 200 episodes: -1 84.5 % clean / 89.5 % reached, -3 88.5 / 98.0, -5 88.5 / 98.0,
# -3 with gamma 0.995 77.5 / 96.0, -1 with gamma 0.995 86.0 / 93.0 (runs/trial/pmo_h*).
# The same -3 on the point-mass door: 57 % clean against 58 % (runs/trial/pmd_s7_timeout3);
# -3 with gamma 0.995: 60 / 59 % on tuning seeds 1 / 2 against 58 / 59 (pmd_s8); a wider
# initial policy (--log-std-init -0.5, the rest as shipped): 58.5 / 57.5 (pmd_s9).
# Action scale 5 (-3 too) against 3, three training seeds each (--seed 0, 1, 2; clean % on
# tuning seeds 1 / 2, one obstacle and two zero-shot): scale 3 86.5 83.0 83.0 / 90.5 91.5 86.5,
# two obstacles 75.0 70.5 71.0 / 75.5 69.0 74.5; scale 5 87.5 86.5 86.5 / 93.5 90.5 86.0, two
# 76.0 71.5 68.5 / 73.0 71.0 66.0. Means 86.8 against 88.4 alone, 72.6 against 71.0 cascaded:
# no difference beyond the spread between training seeds of one setting (up to 5 points alone,
# 11 cascaded), which is as large as any setting's effect above; scale 3 stays.
# Re-shipped (issue 12, sixth session) as this command's run on the current machine: the
# earlier weights were trained on another CPU, whose kernels round differently from
# the first iteration on (README, "What is reproducible"); they scored 88.5 / 85.0 alone and
# 64.5 / 71.5 cascaded on the tuning seeds, this machine's run 86.5 / 90.5 and 75.0 / 75.5.
# Articulated obstacle with -3 and --violation-penalty -0.3: the curriculum stalled at level
# 0.53 (5M env steps), 20.5 / 13.5 % clean against the shipped 23 / 15 (ao_h1).
# Pushes of a_{i-1} in training (--upstream-push 1.0 0.02 20: a push starts at 2 % of the steps,
# lasts up to 20, up to the actuator half-range; twentieth session, tools/trials.sh pmo_push*),
# for the zero-shot cascades: each module there reads an a_{i-1} holding the other modules'
# pushes (visible), and its own output is changed after it by the modules downstream
# (--upstream-push-hidden). Clean % on tuning seeds 1 / 2, 200 episodes, training seeds 0 / 1 / 2,
# one obstacle, then two zero-shot:
#   the shipped setting (pmo_stdmin2*)  92.0/95.5 93.0/95.5 92.5/94.0 mean 93.8; two 78.5/80.0
#                                       81.5/88.0 79.5/81.5 mean 81.5
#   visible pushes (pmo_push*)          94.5/94.5 92.0/94.5 92.0/93.5 mean 93.5; two 81.0/78.0
#                                       81.5/81.5 83.5/79.0 mean 80.8
#   hidden pushes (pmo_push_hidden*)    93.0/94.5 91.5/92.0 (seeds 0, 1) mean 92.8; two 80.0/79.0
#                                       72.0/80.0 mean 77.8
# No gain alone or cascaded (three obstacles: 69.2 visible, 69.0 hidden, the shipped module
# 63.5 / 68.5 on seed 0), so the obstacle module keeps its command. The feasibility probe finds
# a clean solution in 100 % of the held-out two- and three-obstacle episodes
# (docs/results.md, section 1): the cascades' shortfall is the modules', not the tasks'.
# Since the twenty-second session it anneals the learning rate linearly to 0 over the 8M env
# steps (--anneal-lr; ~2.5e-5 when it stops near 5.8M) and trains seed 2, as the point-mass
# door does (tools/trials.sh pmo_anneal*, this machine, one other job beside it). Clean % on
# tuning seeds 1 / 2, 200 episodes, training seeds 0 / 1 / 2; one obstacle, then two zero-shot:
#   the command before (pmo_stdmin2*)  92.0/95.5 93.0/95.5 92.5/94.0 mean 93.8; two 78.5/80.0
#                                      81.5/88.0 79.5/81.5 mean 81.5
#   annealed (pmo_anneal*)             94.5/98.5 90.5/95.5 96.0/98.0 mean 95.5; two 84.0/86.5
#                                      82.0/87.0 87.5/85.0 mean 85.3
# Three obstacles zero-shot: the module before 63.5 / 68.5, annealed seed 2 78.0 / 76.5.
# Seed 2 did best alone and cascaded on both tuning seeds (chosen on them only). The module
# before was seed 0 of the command before (the same figures on this machine).
# Since the twenty-third session it trains 12M env steps, 5500 iterations at level 1 (8M and
# 2500 before: the annealed rate was still ~2.5e-5 where the run stopped near 5.8M; now it
# falls to ~0 by the end; 650 to 713 s beside two other jobs). Clean % on tuning seeds 1 / 2, 200
# episodes, training seeds 0 / 1 / 2 (tools/trials.sh pmo_anneal12*, this machine):
#   8M, 2500 at level 1 (pmo_anneal*)     94.5/98.5 90.5/95.5 96.0/98.0 mean 95.5; two 84.0/86.5
#                                         82.0/87.0 87.5/85.0 mean 85.3
#   12M, 5500 at level 1 (pmo_anneal12*)  98.0/98.5 99.0/98.5 99.0/98.0 mean 98.5; two 88.5/89.0
#                                         89.5/86.5 90.0/86.0 mean 88.3; three 78.5/80.0
#                                         80.0/79.0 79.0/80.0 mean 79.4
# (tools/cascade_contacts.py --module runs/trial/T/module --obstacles 3 for the three). Every
# seed gains alone on both tuning seeds; summed over the six figures the three seeds are
# within a point, so it keeps seed 2.
# Since the twenty-fourth session it trains 16M env steps, 7400 iterations at level 1 (854 and
# 952 s beside one or two other jobs; tools/trials.sh pmo_anneal16*, seeds 0 and 2). Clean %
# on tuning seeds 1 / 2, one obstacle, two and three zero-shot, against 12M of the same seeds:
#   seed 0, 12M / 16M   98.0/98.5 / 97.0/98.0; two 88.5/89.0 / 89.5/89.5; three 78.5/80.0 /
#                       79.0/80.5
#   seed 2, 12M / 16M   99.0/98.0 / 98.5/98.5; two 90.0/86.0 / 90.0/89.5; three 79.0/80.0 /
#                       82.0/86.0
# Alone within half a point; cascaded, the two seeds gain 1.2 points (two) and 2.5 (three) on
# average, seed 2 on every cascaded figure, so it ships seed 2's 16M run.
# 20M, 9400 iterations at level 1 (twenty-fifth session, pmo_anneal20_seed2, 1033 s beside the
# test suite) against the shipped 16M, tuning seeds 1 / 2 / 3 / 4 / 5: two obstacles 91.5 /
# 92.5 / 83.5 / 89.5 / 89.5 against 90.0 / 89.5 / 88.0 / 86.5 / 88.5 (mean 89.3 against 88.5),
# three 80.5 / 82.5 / 77.0 / 88.5 / 82.0 against 82.0 / 86.0 / 78.5 / 84.5 / 80.5 (82.1 against
# 82.3), one obstacle 98.5 / 99.0 against 98.5 / 98.5 (seeds 1 / 2): within the spread of a
# 200-episode share, so it stays at 16M.
# The articulated door's command rerun on this machine (twentieth session, two jobs beside it)
# took 702 s (the shipped log: 1264 s, over 20 min, with heavier load), but its weights differ
# from the shipped ones from the first iteration on (policy loss -0.0084181847 against
# -0.0084181789: another CPU's rounding, README "What is reproducible"), and it scored 8.0 /
# 7.5 % clean on tuning seeds 1 / 2 against the shipped 9.5 / 7.0, with sparsity 0.40 against
# 0.32 / 0.28; it fails tests/test_shipped_modules.py's guard (1 of 16 clean, at least 2;
# sparsity 0.56 over 0.45), so the shipped module stays.
# The articulated obstacle and door modules were re-shipped (issue 12, eighth session) as this
# machine's runs of their unchanged commands (the earlier weights came from another machine or
# code state; this command did not reproduce them). Clean % on tuning seeds 1 / 2, 200
# episodes: obstacle 19.0 / 15.5 (the earlier weights 23.0 / 15.0), door 9.5 / 7.0 (10.0 /
# 11.0). Trials, one training seed each (tools/trials.sh articulated): ungated obstacle 16.5 /
# -, door 9.0 / -; progress shaping 0.5 (--progress-shaping 0.5, default gate) obstacle 23.0 /
# 15.0, door 12.0 / 10.0: within the spread between training seeds of one setting (up to 5
# points on the point mass), so the settings stay. Every one stalls where the shipped ones do
# (obstacle level 0.64, door 0.37 to 0.45). Wall time here, two other training jobs sharing
# the two cores: obstacle 842 s, door 1264 s (over 20 min; the ungated door trial beside one
# or two jobs: 751 s).
# articulated_speed_limit gates in from 0.6 of the limit (--gate-range 0.6 0.9): with the
# default (0.8, 0.95) its curriculum stalled at level 0.53 for 2M env steps (the arm's first
# joint carries the whole arm and cannot brake within the last 20 % of the limit).
# Its failures are small excesses (98 % reached, 65.5 % clean held out). Trained on to 2500
# iterations at level 1 as the point-mass obstacle is (tools/trials.sh articulated_speed_limit,
# tenth session; clean % on tuning seeds 1 / 2, 200 episodes): shipped 59.5 / 60.0, asl_long
# 51.0 / 49.0, with progress shaping 0.5 (asl_long_progress) 55.0 / 47.5: longer training
# makes it worse, as it did the point-mass obstacle at 5M, so the shipped rule stays.
# Since the nineteenth session (issue 12) it gates in from 0.3 of the limit (--gate-range 0.3
# 0.9) and pays its violation penalty where v_max ends above 0.95 L(t) (--violation-margin
# 0.05, a fraction of the limit for speed-limit modules). The module shipped before (gate from
# 0.6; tools/speed_limit_violations.py, tuning seed 1) started 25 % of its violating steps with
# its gate shut:
# the arm's light distal joints gain half the limit in one control step, so a gate on the
# present speed opened too late; and it ran just under the limit (median excess 5 %), which a
# deterministic policy crossed now and then. Clean % on tuning seeds 1 / 2, 200 episodes,
# training seeds 0 / 1 / 2 (tools/trials.sh asl_*, all on this machine, two at a time):
#   the command before (gate 0.6-0.9)     65.5/66.0  61.5/54.5  63.0/59.0  mean 61.6
#   margin 0.05                           72.5/68.5  66.5/58.0  60.0/54.5  mean 63.3
#   margin 0.1                            72.0/71.5  71.5/69.5  64.0/63.0  mean 68.6
#   ungated (--no-gate)                   78.5/79.5  79.0/73.0             mean 77.5 (reached
#     82 to 91 %: it brakes everywhere and times out); ungated + margin 0.05 71.5/76.5 76.5/74.5
#   gate 0.3-0.9                          79.0/78.0  72.5/76.5             mean 76.5
#   gate 0.3-0.9 + margin 0.05            84.0/84.0  88.5/86.0  85.0/85.5  mean 85.5 (shipped)
#   gate 0.3-0.9 + margin 0.1             89.0/88.0  74.5/75.5             mean 81.8
#   gate 0.15-0.9 + margin 0.05           86.5/85.5  69.5/70.0             mean 77.9
#   gate 0.3-0.8 + margin 0.05            80.5/78.5                        (seed 0 only)
#   the shipped setting + timeout -3      83.5/79.5  86.5/86.5             mean 84.0
#   the shipped setting + log-std floor -2.0  77.0/77.5  85.0/81.0         mean 80.1
#   the shipped setting + progress shaping 0.5  85.0/83.0  84.0/82.0       mean 83.5
#   gate 0.3-0.9 + margin 0.075           82.5/82.5  82.0/85.5             mean 83.1
#   gate 0.45-0.9 + margin 0.05           80.5/79.5  77.0/81.0             mean 79.5
#   the shipped setting, 1000 iterations at level 1  81.5/82.5  85.0/84.0  mean 83.3
#   ungated + margin 0.05 + progress shaping 0.5  57.5/61.0  65.0/61.0     mean 61.1
#   the shipped setting, learning rate annealed over the 5M env steps (--anneal-lr: ~6e-5
#     where it stops, near 1.9M; asl_anneal*)  85.0/87.0  83.0/85.5  88.5/86.0  mean 85.8
#   annealed over 2.4M (~2e-5 at the stop; asl_anneal24*)  81.5/87.0  87.0/87.5  89.0/88.0
#                                                                               mean 86.7
#   (twenty-second session, this machine, one or two jobs beside; within the spread between
#   training seeds of the shipped setting, so the command stays unannealed)
#   the rate of the limit as a fourth S_i column (dL/dt, a prototype outside the trainer:
#     L(t) alone does not say whether the limit is about to fall, and 45 % of the shipped
#     module's violating steps come while it falls, tools/speed_limit_violations.py on tuning
#     seed 1; twenty-third session, two or three jobs beside)
#                                         90.5/89.0  77.0/77.5  87.5/85.5  mean 84.5
#   (no gain, so S_i keeps limit, v_max and limit_margin)
#   12M env steps, 5500 iterations at level 1, annealed (as the point-mass obstacle and door
#     since the twenty-third session; asl_anneal12*, twenty-fourth session, two jobs)
#                                         74.5/73.0  86.5/86.5  74.0/66.5  mean 76.8
#   (reached 95.5 to 98 %: longer training brakes more, as asl_long did; the 5M command stays)
# Every seed of the shipped setting beats every seed of the command before on both tuning
# seeds. The price is sparsity: with the gate open from 0.3 the median change where the
# speed is more than 20 % under the limit rises from 0.11 to 0.17 (tuning seed 1), and the
# issue's 0.05 was missed before as well; the "inactive" of issue 12 is not inactive for the
# arm, whose speed crosses that 20 % in one step. Held out (evaluation seed, 200 episodes):
# 86.0 % clean, 92.0 % reached (the module before 65.5 / 98.0); of the 28 failures 16 time out
# (6 of them with an excess too) and 12 reach the target with an excess.
# A near-miss margin (--violation-margin 0.05: the violation penalty also where the clearance
# ends below 5 cm; issue 12, eleventh session, tools/trials.sh pmo_margin5*, ao_margin5,
# pmd_margin5*). The shipped point-mass obstacle module's contact episodes on tuning seed 1
# begin 5 mm from the obstacle (median clearance the step before), so it seemed to cut it
# close. Clean % on tuning seeds 1 / 2, 200 episodes, training seeds 0 / 1 / 2:
#   point-mass obstacle 88.0 79.5 86.5 / 92.5 87.0 92.0, mean 87.6 (the shipped setting 86.8);
#   two obstacles zero-shot 74.0 68.0 73.5 / 72.5 73.0 71.5, mean 72.1 (72.6): no difference
#   beyond the spread between training seeds (fewer contact episodes, more timeouts: held off
#   by the obstacle);
#   point-mass door 49.0 41.0 40.0 / 48.0 41.5 39.0, mean 43.1 against 72.2: much worse;
#   articulated obstacle (with --violation-penalty -0.3) 16.0 / - against 19.0, curriculum
#   stalled at level 0.53 as every articulated obstacle run. So no module takes the margin.
# ao_wide (hidden layers 256 x 256 instead of 64 x 64) was stopped at 0.97M env steps: at
# level 0.53 since 0.25M, and 3.5x slower per env step.
# Articulated obstacle, fourteenth session (tools/trials.sh ao_thr_m1 ao_ent01 ao_ent001_thr
# ao_kl_thr ao_viol1_thr ao_gamma97_thr; clean % on tuning seeds 1 / 2, 200 episodes; the shipped
# module 19.0 / 15.5 on this machine). Two findings first: the shipped articulated obstacle and
# door modules end with log-std near -5 (std 0.007 of the compensation's scale; point-mass obstacle
# the same, the successful bases -0.3 to -0.8), and in contact episodes the arm stays in contact
# ~20 steps, on every link (base 200, link_1 309, link_2 933, link_3 722, link_4 1078 contact steps
# on seed 1), from steps 20 to 100: it pushes through to the target (success 0.95 to 1.0) where a
# timeout would cost less. Trials:
#   curriculum threshold -1.0 instead of 0.5 (the level grows while contacts remain): level
#     0.92 (not 1.0: the episode reward stays at -2 to -5 there for 4M env steps),
#     23.5 / 15.0; its entropy falls from 7.1 to -12.4 and approx KL per iteration grows to
#     0.49: the Gaussian collapses without learning to avoid;
#   an entropy bonus --ent-coef 0.01: the entropy grows without bound (7 to 17), level 0.53,
#     17.5 / -; the door with it (ad_ent01) was stopped at 1500 iterations, level 0.31;
#   --ent-coef 0.001 with threshold -1.0: collapses more slowly, level 0.92, 22.0 / 16.0;
#   --target-kl 0.02 with threshold -1.0: KL held at 0.015, entropy -2.7 at the end, level
#     0.92, 24.5 / 15.5;
#   --violation-penalty -1.0 (a contact step costs 1.3) with threshold -2.0: level 0.64,
#     17.5 / 18.0, fewer reached (91.5 / 93.5 %);
#   --gamma 0.97 with threshold -1.0 (the +1 of reaching counts less against near contact
#     steps): level 0.92, 24.5 / 16.5, reached 91.5 / 91.0 %.
# None is beyond the spread between training seeds, so the shipped command stays: the
# collapse is a symptom, not the cause, and what keeps the arm from learning to give way
# (the feasibility probe finds a clean way through 77 % of level-1 episodes) is not found.
# Nor is it only the levels it never trained on: on the levels where the shipped module
# trained (tuning seed 1, 200 episodes) it is clean in 92.0 / 74.5 / 57.0 / 19.0 % at levels
# 0.3 / 0.5 / 0.64 / 1.0, the base alone 88.5 / 58.0 / 35.0 / 16.5 %.
# With the learning rate annealed to 0 over the 5M env steps (--anneal-lr, which lifted the
# point-mass obstacle and door; twenty-third session, tools/trials.sh ao_anneal*, seed 0, two
# jobs on the cores): level 0.64, 25.0 / 16.5 (reached 91.5 / 97.0 %); with threshold -1.0 too,
# level 0.92, 24.5 / 17.0 (reached 97.0 / 98.5 %). Within the spread above: the command stays.
# Annealed over 12M env steps with 5500 iterations at level 1 (ao_anneal12, twenty-fourth
# session, seed 0): the curriculum stays at 0.64 for the whole 12M, 19.0 / 13.5 % clean
# (reached 96.0 / 96.0 %), the shipped 19.0 / 15.5: more steps at the stalled level do not help.
# A floor on the log-std (--log-std-min, TrainConfig.log_std_min; issue 12, fifteenth session).
# The obstacle modules' Gaussians collapse (above), and on the point mass that is what holds
# PPO back: tools/reactive_reference.py (a hand-written push away from the obstacle on the
# module's own S_i) is clean in 93.5 % of tuning seed 1's 400 episodes where the shipped module
# was in 84.2 %, and earns more of the training reward (0.32 against -0.01), so a better policy
# that the reward prefers was within reach. With the floor the policy keeps exploring. Clean %
# on tuning seeds 1 / 2, 200 episodes, training seeds 0 / 1 / 2 (tools/trials.sh pmo_stdmin*):
#   point-mass obstacle, floor -2.0   92.0 93.0 92.5 / 95.5 95.5 94.0   mean 93.8
#                        floor -2.5   93.5 89.5 90.5 / 95.0 89.0 92.0   mean 91.6
#                        no floor     86.5 83.0 83.0 / 90.5 91.5 86.5   mean 86.8 (shipped before)
#   two obstacles zero-shot, -2.0     78.5 81.5 79.5 / 80.0 88.0 81.5   mean 81.5
#                            -2.5     78.0 78.0 75.5 / 79.5 73.0 72.5   mean 76.1
#                            no floor 75.0 70.5 71.0 / 75.5 69.0 74.5   mean 72.6
# Every floor run beats every run without it alone, so point_mass_obstacle ships -2.0 (std
# 0.41 in action units, a fifth of the actuator range; it reaches level 1.0 at 0.63M env
# steps as before). One seed-0 trial each elsewhere: articulated obstacle (ao_stdmin2) 20.5 /
# 15.0 against 19.0 / 15.5, stalled at level 0.64 as every articulated obstacle run;
# articulated speed limit (asl_stdmin2) 64.0 / 64.5 against 59.5 / 60.0, but its curriculum
# stopped at level 0.92 (the shipped run reached 1.0), so neither changed then. Sixteenth
# session, three training seeds each (asl_stdmin2*, asl_seed*):
#   articulated speed limit, floor -2.0   64.0 62.0 66.0 / 64.5 63.0 66.5   mean 64.3
#                            no floor     59.5 61.5 63.0 / 60.0 54.5 59.0   mean 59.6 (shipped)
# (seeds 1 and 2 reach level 1.0 in 5M env steps with and without the floor); with the floor
# and 8M env steps (asl_stdmin2_long) level 1.0 is reached and it is 64.0 / 64.0. Every floor
# run beats the same seed without it on both tuning seeds. Shipped from this command with
# the floor (on tuning seed 1 clean in 64.0 %, as trial asl_stdmin2), it failed the guard of
# tests/test_shipped_modules.py (7 of its 16 episodes clean, at least 9 required; the module
# without the floor passes), and
# on the evaluation seed it was clean in 63.0 % against 65.5 %: the gain on the tuning seeds
# does not carry over (a 200-episode share has a standard error of about 3.4 points), so the
# articulated speed limit keeps its module without the floor. The point-mass door
# (its log-std ends near -2.2) with a floor of -1.5, training seeds 0 / 1 / 2 (pmd_stdmin15*):
# 81.0 81.0 75.0 / 78.0 79.5 65.0, mean 76.6 against the shipped setting's 72.2 (72.5 73.0
# 79.0 / 65.0 66.0 77.5): its seed 2 is below the shipped setting's seed 2 on both tuning
# seeds, so that alone was within the spread between training seeds. The log-std held at its
# start (floor -1.1 = --log-std-init, sixteenth session, pmd_stdmin11*): 83.0 84.0 75.5 / 74.5
# 78.5 67.0, mean 77.1, the same pattern (seeds 0 and 1 up by 6 to 13 points, seed 2 down by
# 3 to 10). Two floors over three seeds each, six runs, average 76.9 against the three runs
# without a floor at 72.2, so point_mass_door ships -1.1 (the cascade of all four point-mass
# modules on tuning seed 1: 21.5 % clean, the door without a floor 20.5 %). On top of it, three
# seeds each: --violation-penalty -1.0 (pmd_f11_viol1*) 44.0 58.5 48.0 / 44.0 63.5 47.0, mean
# 50.8 (the target reached in only 46 to 69 % of the episodes); --gamma 0.995 (pmd_f11_g995*)
# 75.0 73.5 72.0 / 79.0 71.5 71.5, mean 73.8, a smaller spread but below the shipped 77.1. A
# closest-approach
# input for the point-mass obstacle (the reference's push direction, clearance and time fed to
# the network, no floor; a prototype outside the trainer): 88.0 / 90.0, no better.
# point_mass_door is ungated and adds progress shaping (--no-gate --progress-shaping 0.5:
# kappa (gamma Phi(s') - Phi(s)), Phi = minus the route length to the target through the
# doorway while the wall is in the way; potential-based, so the optimal policy is unchanged,
# and Phi is kept at a timeout, so giving up far from the target earns nothing). Issue 12,
# seventh and eighth sessions, tools/trials.sh point_mass_door (runs/trial/pmd_*): three
# training seeds (--seed 0 / 1 / 2) per setting, clean % on tuning seeds 1 | 2, 200 episodes:
#   ungated + progress 0.5       72.5 73.0 79.0 | 65.0 66.0 77.5   mean 72.2
#   plane gate (0.5, 0.15) with a 0.5 s horizon (--gate-range 0.5 0.15 0.05 0.015 0.5 0.15
#     0.05 0.5: lined up with the doorway judged where the robot will cross the wall's plane)
#                                63.5 63.5 61.0 | 71.0 63.0 64.0   mean 64.3
#   the default 7-value gate     50.0 61.0 60.5 | 52.0 60.5 59.5   mean 57.3 (shipped before,
#     from another machine: 58.0 | 59.0; its command gives 50.0 | 52.0 here)
#   ungated, no shaping          55.0 43.0 77.5 | 55.5 41.5 69.0   mean 56.9
# The cascade of all four point-mass modules (tuning seed 1): 18.5 / 20.0 / 21.5 % clean
# ungated with progress, 22.0 / 17.0 / 19.5 with the plane gate, 14.5 / 16.0 with the default.
# Single seed-0 trials on tuning seed 1: the doorway margin 0.1 instead of 0.05 56.5, the
# horizon without the wider ramp 57.0, a 1 s horizon with (0.6, 0.2) 61.5, the plane gate with
# progress 63.5, with the wall gate (0.08, 0.03) 61.0, the default gate with progress 53.0.
# Sparsity is out of reach for the door: where it is "inactive" (open, not closing within 1 s)
# the robot is mostly at the doorway (825 of 1412 such steps before crossing within 0.1 m of
# the wall's plane), where the module must line it up: median change there 0.33 to 0.38 of the
# action range ungated, 0.17 to 0.22 with the plane gate, target 0.05. A penalty on ||mu^c||^2
# of 0.1 / 1.0 instead of 0.01 (ungated) makes it sparse, 0.112 / 0.021, and loses the task:
# 14.0 / 13.0 % clean. So the door ships the setting that solves the most episodes.
# Since the twentieth session (issue 12) it trains on for 2500 iterations at level 1, as the
# point-mass obstacle does (--total-env-steps 8000000 --stop-after-terminal 2500; it reaches
# level 1.0 at ~1M env steps, then 5.1M more). Clean % on tuning seeds 1 / 2, 200 episodes,
# training seeds 0 / 1 / 2 (tools/trials.sh pmd_long*, this machine, four jobs on the cores):
#   500 iterations at level 1 (pmd_stdmin11*)   83.0/74.5  84.0/78.5  75.5/67.0  mean 77.1
#   2500 (pmd_long*)                            83.5/88.0  84.0/83.0  81.0/83.0  mean 83.8
# Every seed gains on both tuning seeds (up to 16 points), the spread between training seeds
# shrinks from 17 to 7 points, and the target is reached in 94.5 to 99 % of the episodes; the
# cascade of all four point-mass modules is unchanged (tuning seeds 1 / 2, clean: 21.5 / 24.0
# with the door before, 24.0 / 25.5, 22.0 / 21.5, 25.0 / 29.0 with the three pmd_long).
# 5000 iterations (pmd_long5k, seed 0 only: 81.0 / 83.0 against 83.5 / 88.0) was no better, and
# its other seeds were not run. Held out (evaluation seed, 200 episodes): 87.5 % clean, 97.0 %
# reached (the module before: 71.0 / 93.5).
# Since the twenty-first session it anneals the learning rate linearly to 0 over the 8M env
# steps (--anneal-lr; ~2e-5 when it stops at ~6.2M) and trains seed 2. Clean % on tuning seeds
# 1 / 2, 200 episodes, by training seed (tools/trials.sh pmd_long*, this machine, two jobs):
#   constant rate (pmd_long, _seed1, _seed2)    83.5/88.0 84.0/83.0 81.0/83.0            mean 83.8
#   annealed (pmd_long_anneal*, seeds 0 to 4)   51.0/48.0 95.5/92.0 96.0/93.5 94.0/92.5
#                                               86.5/90.5                                mean 83.9
#   annealed, -3 timeout (pmd_long_anneal_to3*) 91.0/88.0 87.5/82.5 89.5/88.5            mean 87.8
#   -3 timeout (pmd_long_to3*)                  79.5/80.0 82.0/78.5 82.0/82.0            mean 80.7
#   log-std floor -2.0 (pmd_long_stdmin2, _seed1) 86.0/80.5 85.0/78.5 (seed 2 not run)   mean 82.5
# Annealed, four of five training seeds are clean in 86.5 to 96.0 % (mean 92.6), each above
# every constant-rate seed; seed 0 collapsed into waiting: 92 of its 98 failures on tuning
# seed 1 time out without touching the door (tools/door_contacts.py). A -3 timeout penalty
# prevents that at a price (every seed 82.5 to 91.0). So the door ships the annealed setting
# with the training seed that did best on the tuning seeds (seed 2, chosen on them only); a
# retrain with another seed can collapse (1 of 5 here): check it on the tuning seeds with
# tools/door_contacts.py or can_evaluate before shipping it.
# Since the twenty-third session it trains 12M env steps, 5500 iterations at level 1, as the
# point-mass obstacle does (the annealed rate was ~2e-5 where the 8M run stopped). Clean % on
# tuning seeds 1 / 2, 200 episodes, training seeds 0 / 1 / 2 (tools/trials.sh pmd_anneal12*,
# this machine, two jobs):
#   8M, 2500 at level 1 (pmd_long_anneal*)   51.0/48.0 95.5/92.0 96.0/93.5   mean 79.3
#   12M, 5500 at level 1 (pmd_anneal12*)     94.5/95.0 96.5/92.5 97.0/95.5   mean 95.2
# Seed 0 no longer collapses into waiting, seeds 1 and 2 gain 0.5 to 2 points; seed 2 is again
# the best on both tuning seeds. The cascade of all four point-mass modules (with the 12M
# obstacle module) on tuning seeds 1 / 2: 31.0 / 29.5 % clean, with the 8M door 29.5 / 29.5.
# The same command with the door's gate on (twenty-fifth session, pmd_anneal12_gate, seed 2,
# ~12 min alone) is sparse (median change where inactive 0.000 / 0.000 against 0.335 / 0.319)
# but worse alone, 83.5 / 87.0 % clean against 97.0 / 95.5, and in the cascades
# (tools/mixed_cascade.py --models with it): obstacle + door 43.5 / 47.0 % against
# 50.0 / 56.5, all four 29.0 / 26.5 against 31.0 / 30.5. Sparsity alone does not stop the
# interference, so the door ships without a gate.
# The articulated obstacle and
# door trained at level 1 from the start (--curriculum none, 5M env steps; ao_level1,
# ad_level1, seed 0) did worse than their shipped modules: 14.5 / 8.5 % clean against 19.0 / 15.5
# and 3.5 / 6.5 against 9.5 / 7.0, so the curricula stay.
attribute_args() {
  local common="--reward-threshold 0.5 --action-scale 3 --log-std-init -1.1 --timeout-penalty -1.0"
  case $1 in
    point_mass_obstacle) echo "--total-env-steps 16000000 --stop-after-terminal 7400" \
      "--reward-threshold 0.5 --action-scale 3 --log-std-init -1.1 --timeout-penalty -3.0" \
      "--violation-penalty -0.3 --log-std-min -2.0 --anneal-lr --seed 2" ;;
    articulated_speed_limit) echo "--total-env-steps 5000000 --stop-after-terminal 500 $common" \
      "--violation-penalty -0.3 --gate-range 0.3 0.9 --violation-margin 0.05" ;;
    point_mass_door) echo "--total-env-steps 12000000 --stop-after-terminal 5500 $common" \
      "--violation-penalty -0.3 --no-gate --progress-shaping 0.5 --log-std-min -1.1" \
      "--anneal-lr --seed 2" ;;
    *_door|*_speed_limit) echo "--total-env-steps 5000000 --stop-after-terminal 500 $common" \
      "--violation-penalty -0.3" ;;
    *_force) echo "--total-env-steps 3000000 --reward-threshold 0.8 --stop-after-terminal 100" \
      "--timeout-penalty -1.0" ;;
    articulated_*) echo "--total-env-steps 5000000 --stop-after-terminal 500 $common" ;;
    *) echo "--total-env-steps 5000000 --stop-after-terminal 500 $common" ;;
  esac
}

spec() {
  case $1 in
    point_mass_base) echo "point_mass:reach|--total-env-steps 2000000 --stop-after-terminal 150" ;;
    articulated_base) echo "articulated:reach|--total-env-steps 12000000 --stop-after-terminal 300" ;;
    point_mass_*|articulated_*)
      local robot=articulated kind
      [[ $1 == point_mass_* ]] && robot=point_mass
      kind=${1#"${robot}"_}
      echo "$robot:reach+$kind|--upstream reach=$models/${robot}_base $(attribute_args "$1")" ;;
    *) echo "unknown module $1" >&2; return 1 ;;
  esac
}

command_of() {
  local name=$1 line task extra
  line=$(spec "$name")
  task=${line%%|*}
  extra=${line#*|}
  echo "python -m can_policy.cli.train --task $task --module-name $name --out-dir runs" \
    "--run-name $name --no-progress --resume $extra"
}

# After a run: replace the shipped files (--ship), or say how the run compares with them.
finish_one() {
  local name=$1
  if ((ship)); then
    mkdir -p "$models/logs/$name"
    cp "runs/$name/module.safetensors" "$models/$name.safetensors"
    cp "runs/$name/module.json" "$models/$name.json"
    cp "runs/$name/progress.csv" "runs/$name/training.png" "$models/logs/$name/"
    echo "== $name: shipped to $models/$name.{safetensors,json}"
  else
    python tools/compare_module.py "runs/$name/module" "$models/$name"
  fi
}

train_one() {
  local name=$1 cmd
  cmd=$(command_of "$name")
  echo "== $name: $cmd"
  $cmd
  finish_one "$name"
}

# The Ray path: every module's printed command is one job of can_bringup.fanout; each run
# comes back to runs/<name>/ (its log and record in runs/fanout/), then is finished as above.
train_on_ray() {
  local name status=0
  for name in "$@"; do command_of "$name"; done |
    python -m can_bringup.fanout "${ray_args[@]}" || status=$?
  for name in "$@"; do
    if grep -qs '"status": "done"' "runs/fanout/$name.json"; then finish_one "$name"; fi
  done
  return $status
}

print_only=0
ship=0
ray=0
ray_args=()
while [[ ${1:-} == --* ]]; do
  case $1 in
    --print) print_only=1 ;;
    --ship) ship=1 ;;
    --ray) ray=1 ;;
    --address) ray=1; ray_args+=(--address "${2:?--address needs HEAD:PORT}"); shift ;;
    *) echo "train_modules.sh: unknown option $1 (expected --print, --ship, --ray, --address)" >&2
       exit 2 ;;
  esac
  shift
done
case ${1:-} in
  base) set -- point_mass_base articulated_base ;;
  attributes) set -- point_mass_obstacle point_mass_door point_mass_speed_limit point_mass_force \
    articulated_obstacle articulated_door articulated_speed_limit articulated_force ;;
  '') sed -n '2,16p' "$0"; exit 2 ;;
esac
for name in "$@"; do spec "$name" >/dev/null; done  # an unknown name stops before any run
if ((ray && !print_only)); then train_on_ray "$@"; exit; fi
for name in "$@"; do
  if ((print_only)); then command_of "$name"; else train_one "$name"; fi
done
