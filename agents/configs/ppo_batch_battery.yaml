# ppo_batch on a dynamic task whose rotary-wing battery can run out (disaster-v1, energy-v1): the
# dynamic tasks' file (ppo_batch_dynamic.yaml: reward_offset 1, so the training return is the
# service_time metric) with hold: move, the actor never holding still (level flight at 5 m/s
# draws 143.6 W against 168.5 W hovering there, docs/dynamics.md). Probe behind the choice, on
# training layouts 2 and 3 after 160 pool episodes, seed 0: the greedy policy without it chose
# hovering or a descent (charged as hovering) on 55-76% of its steps and ran dry at step 260
# (0.352, 0.282); with it it flew all 300 steps (0.446, 0.335). With hold: move and no reward
# offset the same probe gave 0.459, 0.340: the offset made no measured difference beside it.
# Not a tuning study: no search over values.
reward_offset: 1.0
hold: move
