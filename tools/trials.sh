#!/usr/bin/env bash
# Train the tuning trials behind a shipped module's settings (runs/trial/<trial>/, resumable).
#   tools/trials.sh --list              the trial sets and their trials
#   tools/trials.sh --print SET|TRIAL...   print each trial's trainer command, train nothing
#   tools/trials.sh SET|TRIAL...        train them one after another (already finished: skipped;
#                                       a second trials.sh beside it skips what the first trains)
# A trial is the module's shipped command (tools/train_modules.sh --print MODULE) written to
# runs/trial/<trial> with its flags appended (a later flag wins: --gate undoes --no-gate, and
# --gate-range with no values restores the kind's default gate, --log-std-min none removes a
# floor), so that each trial names the gate, the shaping and the log-std floor it trains with
# and means the same whatever the shipped command holds.
# tools/make_results.py evaluates every runs/trial/*/ on the tuning seed (200 episodes) and
# lists it in docs/results.md, section 5; the comments in tools/train_modules.sh quote them.
# Run it inside the environment: ./can-env tools/trials.sh point_mass_door
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

# trial | module | flags appended to the module's shipped command
# pmd_tuned_* start from the shipped door module (--init-module): the figures quoted for them
# were measured from the one shipped before the twentieth session (git show
# 7ab1a6e:can_policy/models/point_mass_door.safetensors and .json), not today's.
# pmd_behind_obstacle* and pmd_tuned_* cascade the door behind the shipped obstacle module
# (--upstream obstacle_0=...): their figures were measured with the one shipped before the
# twenty-second session (git show 4d7cc2e:can_policy/models/point_mass_obstacle.safetensors
# and .json). The pmo trials from before then pin the constant rate and seed 0 the shipped
# obstacle command had (--no-anneal-lr --seed 0), and those from before the twenty-third
# session its budget (--total-env-steps 8000000 --stop-after-terminal 2500).
TRIALS='
pmd_gated         point_mass_door --gate --gate-range --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_gated_seed1   point_mass_door --gate --gate-range --seed 1 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_gated_seed2   point_mass_door --gate --gate-range --seed 2 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_t1_margin     point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.3 0.1 0.1 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t2_progress   point_mass_door --gate --gate-range --progress-shaping 0.5 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t3_lookahead  point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.3 0.1 0.05 0.5 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t4_plane      point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.5 0.15 0.05 0.5 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t4_seed1      point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.5 0.15 0.05 0.5 --seed 1 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_t4_seed2      point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.5 0.15 0.05 0.5 --seed 2 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_t7_plane1s    point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.6 0.2 0.05 1.0 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t8_plane_progress point_mass_door --gate --gate-range 0.5 0.15 0.05 0.015 0.5 0.15 0.05 0.5 --progress-shaping 0.5 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t9_plane_wall point_mass_door --gate --gate-range 0.5 0.15 0.08 0.03 0.5 0.15 0.05 0.5 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_nogate        point_mass_door --no-gate --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_nogate_seed1  point_mass_door --no-gate --seed 1 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_nogate_seed2  point_mass_door --no-gate --seed 2 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_t6_nogate_progress point_mass_door --no-gate --progress-shaping 0.5 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_t6_seed1      point_mass_door --no-gate --progress-shaping 0.5 --seed 1 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_t6_seed2      point_mass_door --no-gate --progress-shaping 0.5 --seed 2 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_nogate_pen0.1 point_mass_door --no-gate --compensation-penalty 0.1 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_nogate_pen1   point_mass_door --no-gate --compensation-penalty 1.0 --progress-shaping 0 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_margin5       point_mass_door --violation-margin 0.05 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_margin5_seed1 point_mass_door --violation-margin 0.05 --seed 1 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_margin5_seed2 point_mass_door --violation-margin 0.05 --seed 2 --log-std-min none --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
ad_nogate         articulated_door --no-gate --progress-shaping 0
ad_progress       articulated_door --gate --gate-range --progress-shaping 0.5
ao_nogate         articulated_obstacle --no-gate --progress-shaping 0
ao_progress       articulated_obstacle --gate --gate-range --progress-shaping 0.5
ao_wide           articulated_obstacle --hidden-sizes 256 256
pmo_margin5       point_mass_obstacle --violation-margin 0.05 --log-std-min none --no-anneal-lr --seed 0 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_margin5_seed1 point_mass_obstacle --violation-margin 0.05 --seed 1 --log-std-min none --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_margin5_seed2 point_mass_obstacle --violation-margin 0.05 --seed 2 --log-std-min none --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
ao_margin5        articulated_obstacle --violation-penalty -0.3 --violation-margin 0.05
ao_thr_m1         articulated_obstacle --reward-threshold -1.0
ao_ent01          articulated_obstacle --ent-coef 0.01
ad_ent01          articulated_door --ent-coef 0.01
ao_ent001_thr     articulated_obstacle --ent-coef 0.001 --reward-threshold -1.0
ao_kl_thr         articulated_obstacle --target-kl 0.02 --reward-threshold -1.0
ao_viol1_thr      articulated_obstacle --violation-penalty -1.0 --reward-threshold -2.0
ao_gamma97_thr    articulated_obstacle --gamma 0.97 --reward-threshold -1.0
pmo_stdmin2       point_mass_obstacle --log-std-min -2.0 --no-anneal-lr --seed 0 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_stdmin25      point_mass_obstacle --log-std-min -2.5 --no-anneal-lr --seed 0 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_stdmin2_seed1 point_mass_obstacle --log-std-min -2.0 --seed 1 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_stdmin2_seed2 point_mass_obstacle --log-std-min -2.0 --seed 2 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_stdmin25_seed1 point_mass_obstacle --log-std-min -2.5 --seed 1 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_stdmin25_seed2 point_mass_obstacle --log-std-min -2.5 --seed 2 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
ao_stdmin2        articulated_obstacle --log-std-min -2.0
asl_stdmin2       articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --log-std-min -2.0
asl_stdmin2_long  articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --log-std-min -2.0 --total-env-steps 8000000 --stop-after-terminal 2500
asl_stdmin2_seed1 articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --log-std-min -2.0 --seed 1
asl_stdmin2_seed2 articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --log-std-min -2.0 --seed 2
asl_seed1         articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --log-std-min none --seed 1
asl_seed2         articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --log-std-min none --seed 2
asl_seed0         articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --seed 0
asl_margin5       articulated_speed_limit --gate-range 0.6 0.9 --violation-margin 0.05
asl_margin5_seed1 articulated_speed_limit --gate-range 0.6 0.9 --violation-margin 0.05 --seed 1
asl_margin5_seed2 articulated_speed_limit --gate-range 0.6 0.9 --violation-margin 0.05 --seed 2
asl_margin10      articulated_speed_limit --gate-range 0.6 0.9 --violation-margin 0.1
asl_margin10_seed1 articulated_speed_limit --gate-range 0.6 0.9 --violation-margin 0.1 --seed 1
asl_margin10_seed2 articulated_speed_limit --gate-range 0.6 0.9 --violation-margin 0.1 --seed 2
asl_nogate        articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --no-gate
asl_nogate_seed1  articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --no-gate --seed 1
asl_nogate_margin5 articulated_speed_limit --gate-range 0.6 0.9 --no-gate --violation-margin 0.05
asl_nogate_margin5_seed1 articulated_speed_limit --gate-range 0.6 0.9 --no-gate --violation-margin 0.05 --seed 1
asl_gate03_margin5 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05
asl_gate03_margin5_seed1 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --seed 1
asl_gate03_margin5_seed2 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --seed 2
asl_gate03        articulated_speed_limit --violation-margin 0 --gate-range 0.3 0.9
asl_gate03_seed1  articulated_speed_limit --violation-margin 0 --gate-range 0.3 0.9 --seed 1
asl_gate03_margin10 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.1
asl_gate03_margin10_seed1 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.1 --seed 1
asl_gate015_margin5 articulated_speed_limit --gate-range 0.15 0.9 --violation-margin 0.05
asl_gate015_margin5_seed1 articulated_speed_limit --gate-range 0.15 0.9 --violation-margin 0.05 --seed 1
asl_gate03_08_margin5 articulated_speed_limit --gate-range 0.3 0.8 --violation-margin 0.05
asl_gate03_margin5_to3 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --timeout-penalty -3.0
asl_gate03_margin5_to3_seed1 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --timeout-penalty -3.0 --seed 1
asl_gate03_margin5_floor articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --log-std-min -2.0
asl_gate03_margin5_floor_seed1 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --log-std-min -2.0 --seed 1
asl_g03m5_progress articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --progress-shaping 0.5
asl_g03m5_progress_seed1 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --progress-shaping 0.5 --seed 1
asl_g03m75        articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.075
asl_g03m75_seed1  articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.075 --seed 1
asl_g045m5        articulated_speed_limit --gate-range 0.45 0.9 --violation-margin 0.05
asl_g045m5_seed1  articulated_speed_limit --gate-range 0.45 0.9 --violation-margin 0.05 --seed 1
asl_g03m5_term1000 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --stop-after-terminal 1000
asl_g03m5_term1000_seed1 articulated_speed_limit --gate-range 0.3 0.9 --violation-margin 0.05 --stop-after-terminal 1000 --seed 1
asl_nogate_m5_progress articulated_speed_limit --gate-range 0.6 0.9 --no-gate --violation-margin 0.05 --progress-shaping 0.5
asl_nogate_m5_progress_seed1 articulated_speed_limit --gate-range 0.6 0.9 --no-gate --violation-margin 0.05 --progress-shaping 0.5 --seed 1
pmd_stdmin15      point_mass_door --log-std-min -1.5 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_stdmin15_seed1 point_mass_door --log-std-min -1.5 --seed 1 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_stdmin15_seed2 point_mass_door --log-std-min -1.5 --seed 2 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_stdmin11      point_mass_door --log-std-min -1.1 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_stdmin11_seed1 point_mass_door --log-std-min -1.1 --seed 1 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_stdmin11_seed2 point_mass_door --log-std-min -1.1 --seed 2 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_f11_viol1     point_mass_door --log-std-min -1.1 --violation-penalty -1.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_f11_viol1_seed1 point_mass_door --log-std-min -1.1 --violation-penalty -1.0 --seed 1 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_f11_viol1_seed2 point_mass_door --log-std-min -1.1 --violation-penalty -1.0 --seed 2 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_f11_g995      point_mass_door --log-std-min -1.1 --gamma 0.995 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_f11_g995_seed1 point_mass_door --log-std-min -1.1 --gamma 0.995 --seed 1 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_f11_g995_seed2 point_mass_door --log-std-min -1.1 --gamma 0.995 --seed 2 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr
pmd_long          point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --no-anneal-lr --seed 0
pmd_long_seed1    point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --seed 1 --no-anneal-lr
pmd_long_seed2    point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --seed 2 --no-anneal-lr
pmd_long5k        point_mass_door --total-env-steps 14000000 --stop-after-terminal 5000 --no-anneal-lr --seed 0
pmd_long5k_seed1  point_mass_door --total-env-steps 14000000 --stop-after-terminal 5000 --seed 1 --no-anneal-lr
pmd_long5k_seed2  point_mass_door --total-env-steps 14000000 --stop-after-terminal 5000 --seed 2 --no-anneal-lr
pmd_long_anneal point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --seed 0
pmd_long_anneal_seed1 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --seed 1
pmd_long_anneal_seed2 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --seed 2
pmd_long_to3 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --timeout-penalty -3.0 --no-anneal-lr --seed 0
pmd_long_to3_seed1 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --timeout-penalty -3.0 --seed 1 --no-anneal-lr
pmd_long_to3_seed2 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --timeout-penalty -3.0 --seed 2 --no-anneal-lr
pmd_long_stdmin2 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --log-std-min -2.0 --no-anneal-lr --seed 0
pmd_long_stdmin2_seed1 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --log-std-min -2.0 --seed 1 --no-anneal-lr
pmd_long_stdmin2_seed2 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --log-std-min -2.0 --seed 2 --no-anneal-lr
pmd_long_anneal_seed3 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --seed 3
pmd_long_anneal_seed4 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --seed 4
pmd_long_anneal_to3 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --timeout-penalty -3.0 --seed 0
pmd_long_anneal_to3_seed1 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --timeout-penalty -3.0 --seed 1
pmd_long_anneal_to3_seed2 point_mass_door --total-env-steps 8000000 --stop-after-terminal 2500 --anneal-lr --timeout-penalty -3.0 --seed 2
ao_level1 articulated_obstacle --curriculum none --total-env-steps 5000000 --stop-after-terminal 2500
ad_level1 articulated_door --curriculum none --total-env-steps 5000000 --stop-after-terminal 2500
pmo_push point_mass_obstacle --upstream-push 1.0 0.02 20 --no-anneal-lr --seed 0 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_push_seed1 point_mass_obstacle --upstream-push 1.0 0.02 20 --seed 1 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_push_seed2 point_mass_obstacle --upstream-push 1.0 0.02 20 --seed 2 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_push_hidden point_mass_obstacle --upstream-push 1.0 0.02 20 --upstream-push-hidden --no-anneal-lr --seed 0 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_push_hidden_seed1 point_mass_obstacle --upstream-push 1.0 0.02 20 --upstream-push-hidden --seed 1 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
pmo_push_hidden_seed2 point_mass_obstacle --upstream-push 1.0 0.02 20 --upstream-push-hidden --seed 2 --no-anneal-lr --total-env-steps 8000000 --stop-after-terminal 2500
asl_anneal articulated_speed_limit --anneal-lr --seed 0
asl_anneal_seed1 articulated_speed_limit --anneal-lr --seed 1
asl_anneal_seed2 articulated_speed_limit --anneal-lr --seed 2
asl_anneal24 articulated_speed_limit --anneal-lr --total-env-steps 2400000 --seed 0
asl_anneal24_seed1 articulated_speed_limit --anneal-lr --total-env-steps 2400000 --seed 1
asl_anneal24_seed2 articulated_speed_limit --anneal-lr --total-env-steps 2400000 --seed 2
pmo_anneal point_mass_obstacle --anneal-lr --seed 0 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_anneal_seed1 point_mass_obstacle --anneal-lr --seed 1 --total-env-steps 8000000 --stop-after-terminal 2500
pmo_anneal_seed2 point_mass_obstacle --anneal-lr --seed 2 --total-env-steps 8000000 --stop-after-terminal 2500
ao_anneal articulated_obstacle --anneal-lr --seed 0
ao_anneal_thr articulated_obstacle --anneal-lr --reward-threshold -1.0 --seed 0
pmo_anneal12 point_mass_obstacle --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 0
pmo_anneal12_seed1 point_mass_obstacle --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 1
pmo_anneal12_seed2 point_mass_obstacle --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 2
pmd_anneal12 point_mass_door --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 0
pmd_anneal12_seed1 point_mass_door --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 1
pmd_anneal12_seed2 point_mass_door --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 2
pmd_anneal12_gate point_mass_door --gate --seed 2
asl_anneal12 articulated_speed_limit --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 0
asl_anneal12_seed1 articulated_speed_limit --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 1
asl_anneal12_seed2 articulated_speed_limit --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 2
ao_anneal12 articulated_obstacle --total-env-steps 12000000 --stop-after-terminal 5500 --anneal-lr --seed 0
pmo_anneal16 point_mass_obstacle --total-env-steps 16000000 --stop-after-terminal 7400 --anneal-lr --seed 0
pmo_anneal16_seed2 point_mass_obstacle --total-env-steps 16000000 --stop-after-terminal 7400 --anneal-lr --seed 2
pmo_anneal20_seed2 point_mass_obstacle --total-env-steps 20000000 --stop-after-terminal 9400 --anneal-lr --seed 2
asl_long          articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --total-env-steps 8000000 --stop-after-terminal 2500 --log-std-min none
asl_long_progress articulated_speed_limit --violation-margin 0 --gate-range 0.6 0.9 --total-env-steps 8000000 --stop-after-terminal 2500 --progress-shaping 0.5 --log-std-min none
pmd_behind_obstacle point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --extra-reward obstacle_0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_behind_obstacle_door_only point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_behind_obstacle_thr0 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --extra-reward obstacle_0 --reward-threshold 0.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_behind_obstacle_thr-0.5 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --extra-reward obstacle_0 --reward-threshold -0.5 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_behind_obstacle_to3 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --extra-reward obstacle_0 --timeout-penalty -3.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_behind_obstacle_to3_thr0 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --extra-reward obstacle_0 --timeout-penalty -3.0 --reward-threshold 0.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_tuned_behind_obstacle point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --init-module can_policy/models/point_mass_door --weight-initial 1.0 --initial-random-level 1.0 --extra-reward obstacle_0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_tuned_behind_obstacle_door_only point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --init-module can_policy/models/point_mass_door --weight-initial 1.0 --initial-random-level 1.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_tuned_warm_door_only point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --init-module can_policy/models/point_mass_door --weight-initial 1.0 --initial-random-level 1.0 --critic-warmup-iterations 50 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_tuned_warm_to3 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --init-module can_policy/models/point_mass_door --weight-initial 1.0 --initial-random-level 1.0 --critic-warmup-iterations 50 --extra-reward obstacle_0 --timeout-penalty -3.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_tuned_warm_to10_viol0 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --init-module can_policy/models/point_mass_door --weight-initial 1.0 --initial-random-level 1.0 --critic-warmup-iterations 50 --extra-reward obstacle_0 --timeout-penalty -10.0 --violation-penalty 0.0 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0
pmd_tuned_warm_to10_g995 point_mass_door --task point_mass:reach+obstacle+door --upstream reach=can_policy/models/point_mass_base obstacle_0=can_policy/models/point_mass_obstacle --instance door_0 --init-module can_policy/models/point_mass_door --weight-initial 1.0 --initial-random-level 1.0 --critic-warmup-iterations 50 --extra-reward obstacle_0 --timeout-penalty -10.0 --gamma 0.995 --total-env-steps 5000000 --stop-after-terminal 500 --no-anneal-lr --seed 0'
# Sets: the first word of a trial name (pmd: point_mass_door, ad: articulated_door,
# ao: articulated_obstacle, asl: articulated_speed_limit, pmo: point_mass_obstacle); pmd_key
# is the part that decided the shipped door setting
# (three training seeds of each of four settings).
set_members() {
  case $1 in
    point_mass_door) trial_names | grep '^pmd_' ;;
    pmd_key) printf '%s\n' pmd_t6_nogate_progress pmd_t6_seed1 pmd_t6_seed2 pmd_t4_plane \
      pmd_t4_seed1 pmd_t4_seed2 pmd_gated pmd_gated_seed1 pmd_gated_seed2 pmd_nogate \
      pmd_nogate_seed1 pmd_nogate_seed2 ;;
    articulated) trial_names | grep -E '^(ad|ao)_' ;;
    articulated_speed_limit) trial_names | grep '^asl_' ;;
    point_mass_obstacle) trial_names | grep '^pmo_' ;;
    *) return 1 ;;
  esac
}

trial_names() { awk 'NF {print $1}' <<<"$TRIALS"; }

trial_command() {
  local line module flags base
  line=$(awk -v t="$1" '$1 == t' <<<"$TRIALS")
  [[ -n $line ]] || { echo "trials.sh: unknown trial or set $1 (tools/trials.sh --list)" >&2; return 1; }
  module=$(awk '{print $2}' <<<"$line")
  flags=$(cut -d' ' -f3- <<<"$(tr -s ' ' <<<"$line")")
  base=$(tools/train_modules.sh --print "$module")
  base=${base/--out-dir runs --run-name $module/--out-dir runs/trial --run-name $1}
  echo "$base $flags"
}

print_only=0
case ${1:-} in
  --list) for s in point_mass_door pmd_key articulated articulated_speed_limit point_mass_obstacle; do echo "$s: $(set_members $s | xargs)"; done
          exit 0 ;;
  --print) print_only=1; shift ;;
  '') sed -n '2,10p' "$0"; exit 2 ;;
esac
names=()
for arg in "$@"; do
  if members=$(set_members "$arg"); then names+=($members); else names+=("$arg"); fi
done
for name in "${names[@]}"; do
  cmd=$(trial_command "$name") || exit 2
  if ((print_only)); then echo "$cmd"; continue; fi
  if [[ -f runs/trial/$name/module.json ]]; then
    echo "== $name: done (runs/trial/$name/module.json)"
    continue
  fi
  # Another trials.sh may be training it (two side by side use both cores): skip it here.
  mkdir -p runs/trial
  exec {lock}>"runs/trial/.$name.lock"
  if ! flock -n "$lock"; then
    echo "== $name: being trained by another tools/trials.sh, skipped"
    exec {lock}>&-
    continue
  fi
  echo "== $name: $cmd"
  $cmd
  exec {lock}>&-
done
