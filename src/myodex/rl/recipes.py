"""Named training recipes: which algorithm, reward, initial states and learner settings a run starts from.

A recipe is a set of overrides on the defaults of ``EnvConfig`` and ``PPOConfig`` (the paper's
hyperparameters, TCDM's where the paper is silent), written in the same ``KEY=VALUE`` form as the
CLI's ``--env`` / ``--ppo`` options, so ``myodex recipes`` shows exactly what each one changes. A
user's own ``--env`` / ``--ppo`` options apply on top. ``docs/learning.md`` has the evidence for each.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Sequence

from myodex.env.config import EnvConfig
from myodex.overrides import apply_overrides
from myodex.physics import PhysicsConfig
from myodex.rl.config import OffPolicyConfig, PPOConfig, TrainConfig, budget_iterations

# The paper's scene: every physics option where PhysicsConfig.myosuite() differs from the defaults, shipped pre-grasps
# (derived, so a new physics option cannot be left out of it).
MYOSUITE_SCENE = tuple(f"{name}={value}" for name, value in asdict(PhysicsConfig.myosuite()).items()
                       if value != getattr(PhysicsConfig(), name)) + ("pregrasp=shipped", "reference_anchor=myosuite")


@dataclass(frozen=True)
class Recipe:
    name: str
    summary: str
    env: tuple[str, ...] = ()  # EnvConfig overrides
    ppo: tuple[str, ...] = ()  # PPOConfig overrides
    algorithm: str = "ppo"  # myodex.rl.config.ALGORITHMS
    off_policy: tuple[str, ...] = ()  # OffPolicyConfig overrides (SAC, TQC, CrossQ)
    plan_demonstrations: bool = False  # plan each task first and start from a clone of the plans (TrainConfig)

    def env_config(self, base: EnvConfig | None = None) -> EnvConfig:
        return apply_overrides(base or EnvConfig(), self.env)

    def ppo_config(self, base: PPOConfig | None = None) -> PPOConfig:
        return apply_overrides(base or PPOConfig(), self.ppo)

    def off_policy_config(self, base: OffPolicyConfig | None = None) -> OffPolicyConfig:
        return apply_overrides(base or OffPolicyConfig(), self.off_policy)

    def train_config(self, tasks: str, iterations: int | None = None, samples: int | None = None,
                     env: Sequence[str] = (), ppo: Sequence[str] = (), off_policy: Sequence[str] = (),
                     **options: Any) -> TrainConfig:
        """A training run from this recipe: the user's ``env`` / ``ppo`` / ``off_policy`` overrides on
        top, the budget in iterations or samples (default: the paper's), ``options`` the other
        TrainConfig fields."""
        ppo_config = apply_overrides(self.ppo_config(), ppo)
        return TrainConfig(tasks=tasks, iterations=budget_iterations(iterations, samples, ppo_config.samples_per_iteration),
                           recipe=self.name, algorithm=self.algorithm, env=apply_overrides(self.env_config(), env),
                           ppo=ppo_config, off_policy=apply_overrides(self.off_policy_config(), off_policy),
                           **{"plan_demonstrations": self.plan_demonstrations, **options})


# Levers shared by the candidate recipes (docs/learning.md, "Levers"): a start that stays still
# (repaired pre-grasp, muscles holding it, finer shoulder noise), then reward shaping and initial states.
_START = ("muscle_action=hold", "arm_action_scale=0.25")
_SHAPED = _START + ("reference_init=0.5", "hand_pose_scale=1.0", "lifted_tracking_scale=1.0", "effort_scale=0.0")
# More PPO updates per sample, after Lattice's MyoHand settings (lr 2.5e-5, clip 0.3, lambda 0.9).
_HARDER_UPDATES = ("learning_rate=3e-5", "n_epochs=10", "batch_size=128", "clip_range=0.3", "gae_lambda=0.9",
                   "gamma=0.99")
# Exploration annealed from std 0.2 to 0.05 over the first 1M samples: under the nonlinear muscle map,
# zero-mean noise raises the mean excitation, so a stochastic policy's grip is not its mean action's.
_ANNEALED = _HARDER_UPDATES + ("final_log_std=-3.0", "log_std_decay_samples=1000000")
# The same decay, starting once exploration at full noise has had 0.5M samples to find the lift.
_ANNEALED_LATE = _ANNEALED + ("log_std_decay_start=500000",)
# The decay starts when the noisy policy succeeds (stochastic S >= 0.8 at an evaluation), not at a guessed
# sample count, and takes 0.5M samples (the duck continuation annealed over 0.2M from a more mature policy).
_ANNEALED_ON_SUCCESS = _HARDER_UPDATES + ("final_log_std=-3.0", "log_std_decay_samples=500000",
                                          "log_std_decay_success=0.8")
# Temporally and muscle-correlated exploration (gSDE): noise weights on the policy features redrawn every
# 8 steps (160 ms, the muscles' activation dynamics smooth faster noise away); log std -3.5 gives an
# action std of 0.21 at the start, about TCDM's 0.2 (measured: docs/training.md).
_SDE = _HARDER_UPDATES + ("use_sde=true", "sde_sample_freq=8", "log_std_init=-3.5")
# Lift curriculum: the object starts at a fifth of its weight, so that a weak grip already carries it and a
# lift is found, and gets its full weight back linearly over the first 1M samples (evaluations: full weight).
_LIGHT = _SHAPED + ("object_weight=0.2", "object_weight_samples=1000000")
# The shoulder's action 0 follows the reference: the arm carries the pre-grasp hand along the object's
# reference motion, so a lift needs only a grip (holding still now needs the arm held back); no
# reference-state init (its demonstrated arm is not where this arm target goes).
_FOLLOW = _START + ("arm_action=object", "hand_pose_scale=1.0", "lifted_tracking_scale=1.0", "effort_scale=0.0")
# The curriculum plus a broad position term (exp(-10 |dp|), weight 1): objects lifted but not yet
# following their reference (mug, stamp) are paid for closing a 10-30 cm gap, not only the last 1 cm.
_LIGHT_COARSE = _LIGHT + ("coarse_tracking_scale=1.0",)
# The shoulder's whole range: at a quarter of it (_START) the demonstrated grasp cannot carry the object
# within 1 cm of the reference on enough frames for S 0.8 on 11 of the 14 myodex14 tasks (mug-drink3: at
# most 0.64, up to 27 cm short; benchmarks/arm_reach.py, docs/learning.md "Fifth session"). The shoulder's
# initial noise is cut by the same factor 4 (std 0.05), so the start stays as still as at a quarter of the range.
_REACH = _LIGHT_COARSE + ("arm_action_scale=1.0",)
_REACH_PPO = _HARDER_UPDATES + ("arm_log_std_init=-3.0",)
_REACH_PPO_ANNEALED = _REACH_PPO + ("final_log_std=-3.0", "log_std_decay_start=1000000")
# The same decay, started when the noisy policy carries the object (off the table on half the reference's lifted
# frames at an evaluation) instead of at 1M samples: the default's single-task runs carried at 0.12-1.06M samples and
# solved only with the decay that followed (docs/learning.md, "Twenty-second session"); on several tasks the start
# is then the slowest task's carry, not a count guessed per task.
_REACH_PPO_ON_CARRY = _REACH_PPO + ("final_log_std=-3.0", "log_std_decay_carry=0.5")
# A grip to aim for: the demonstrated hand (clipped into the joint ranges) is 2.3-3.2 rad from the pre-grasp
# on stamp-stamp1, cup-drink1 and hammer-use1, where the squared hand-pose term pays nothing; exp(-|dq|)
# pays 0.04-0.10 there and 1 in the grasp (docs/learning.md, "Sixth session").
_GRASP = _REACH + ("coarse_hand_pose_scale=1.0",)
# Starts near the grasp: the solved tasks' pre-grasps already hold their objects (the fingers around the duck,
# in the mug's handle); stamp-stamp1 starts with the hand flat above the knob. A quarter of the resets start
# at t = 0 a quarter, half, three quarters or all of the way to the demonstrated grasp of the last resting
# frame (moved out of the object), so closing the hand is learned in steps (evaluation: the pre-grasp).
_GRASP_INIT = _REACH + ("grasp_init=0.25",)
# Episodes long enough for a late lift: an unlifted object ends a training episode once its reference is
# 25 cm away (cup-drink1 at step ~22 of 99), so a lift found after that earns nothing. 2 m is more than any
# reference travels from its start (at most 1.72 m, spherelarge-pass1), so training episodes end by the hand
# rule or the horizon.
_LONG = _REACH + ("training_fail_distance=2.0",)
# Paid for holding the object between the thumb and one or two fingers (MuJoCo contact sensors): stamp-stamp1's
# policy never touches the stamp with the thumb (it tips it over), and squeezing harder from demonstrated states
# slips more, so a grip that carries has to be found by the learner; the joint-space pose terms cannot aim at
# one (the demonstrated postures penetrate the object and leave the joint ranges).
_GRIP = _REACH + ("grip_scale=1.0",)
# Restarts where the policy itself held the object up (off the table): a policy that lifts the object for part
# of an episode and loses it gets a quarter of its resets at such states (physical grips, unlike the
# demonstrated states, which drop the object in 5-10 steps), so it has the carry to practise.
_HELD = _REACH + ("held_init=0.25",)
# Every grasp lever at once (the issue: "expect to need several levers together"), each answering one
# measured failure of stamp-stamp1 / cup-drink1 under 'shaped-reach': starts near a synthesised grasp (the
# hand starts 2.3-2.9 rad from the demonstrated one, which, clipped into the joint ranges, holds nothing:
# on stamp-stamp1 the thumb is 24 mm off the stamp and a search from it only tips the stamp, while from the
# synthesised grasp it lifts it off the table; benchmarks/grasp_feasibility.py), the grip term (its policy
# never touched the stamp with the thumb), the lift bonus only off the table (it was paid for tipping the
# stamp onto its edge), restarts where the policy held the object off the table (to practise the carry),
# long training episodes (the cup's reference leaves at step ~22). Reference-state init drops to a quarter
# (those states drop the object in 5-10 steps), so a quarter of the resets stay at the pre-grasp the
# evaluation starts from.
_GRASP_ALL = _REACH + ("reference_init=0.25", "grasp_init=0.25", "grasp_target=synthesised", "held_init=0.25",
                       "grip_scale=1.0", "lift_off_table=true", "training_fail_distance=2.0")
# A reverse curriculum on those starts: uniformly over 10 levels the stamp policy lifts from half of the way to
# the grasp and never from 0.4 (a fortieth of the resets each); here most of the near-grasp starts sit at the
# lowest level it already lifts from and the two below it, so the starts walk back toward the pre-grasp.
_GRASP_FRONTIER = _GRASP_ALL + ("grasp_levels=10", "grasp_schedule=frontier")
# And a pose term toward that grasp: the policy lifts from half of the way to it and not from 0.4; the term pays for
# every step of the closing from the pre-grasp (exp(-|q_hand - q_grasp|): 0.17 at the stamp's pre-grasp, 0.41 half
# of the way there).
_GRASP_POSE = _GRASP_FRONTIER + ("grasp_pose_scale=1.0",)
# And action 0's arm reaching the grasp's arm over the resting frames, then carrying it (no reference states: their
# demonstrated arm is not on that path). The stamp policy lifts from a near-grasp start's arm posture with the
# pre-grasp hand and never from the pre-grasp arm with the start's hand (benchmarks/start_arm_swap.py). Grasp
# synthesis v2 for every task: v1's cup grasp overlaps the hand's own geoms by 11.4 mm with almost no opposition
# (normal cosines -0.29 / -0.08), v2's has none and -0.83 / -0.99; on the stamp both oppose (docs/environment.md).
_GRASP_ARM = _GRASP_POSE + ("arm_action=grasp", "reference_init=0.0", "grasp_synthesis=v2")
# And that path led by the shoulder servos' lag (tau = 0.12-0.13 s): at action 0 the arm then trails it 6-8x less
# (benchmarks/arm_servo_lag.py), where the policy had to learn the lead; mug-drink3 lost its fast lowering to it.
_GRASP_ARM_LED = _GRASP_ARM + ("arm_feedforward=velocity",)
# That carry kept inside the arm's joint ranges: solved for the hand's pose alone, it leaves them on every myodex14
# task, and with the arm at the targets it can reach the held object stays within 1 cm on 6-83% of the carried
# frames (stamp-stamp1 8%, mug-drink3 52%); solved within the ranges, position first, on all of them
# (benchmarks/arm_path_range.py).
_GRASP_ARM_IN_RANGE = _GRASP_ARM + ("arm_path=in-range",)
# And that in-range path led by the servos' lag: it solves 7 of the 8 panel runs, the two that the unled carry did not
# (duck-lift's and cup-drink1's seed 1) among them, not cup-drink1's seed 0 (docs/learning.md, "Twenty-seventh
# session", "Twenty-eighth session"). At action 0 it trails the path 4-9x less than without the lead, and less than a
# time-shifted path (the reference tau ahead) does, over the lowerings too. Its grasps come from synthesis v5 (v2 with
# its zero-normal hole closed, searched again where the grasp does not oppose): on the panel, train-play1, banana-pass1
# and airplane-pass1 it finds v2's postures bit for bit, so the runs above stand; v2's search passed through the hole on
# 12 of 18 other tasks tried and ended in it on mouse-lift and wineglass-drink2, where v4's first search finds no
# opposed grasp either (docs/environment.md, grasp_synthesis).
# MuJoCo at 4 ms (5 substeps of the 20 ms control step) instead of myosuite's 2 ms: every run behind the default
# recipes' numbers ran so (the panel, the prior, the Adroit's solves), at about twice the speed. Policies trained at
# 2 ms lose at most 0.07 of S at 4 ms, and a 4 ms duck-lift policy scores 1.000 at 2 ms (docs/environment.md,
# "Timestep"). TCDM runs the Adroit at 4 ms too. `paper` and the EnvConfig default keep myosuite's 2 ms.
_STEP_4MS = ("substeps=5",)
_GRASP_ARM_IN_RANGE_LED = _GRASP_ARM_IN_RANGE + ("arm_feedforward=velocity", "grasp_synthesis=v5") + _STEP_4MS
# CrossQ as sb3-contrib configures it by default: a 1024-1024 critic, learning rate 1e-3.
_CROSSQ = ("critic_layers=1024,1024", "learning_rate=1e-3")

# The Adroit (position servos, no muscles, no demonstrated Adroit joints): the levers that need neither, on
# shaped-harder's PPO updates: lifted-phase and broad tracking, no effort term, the lift curriculum, the grip
# term and restarts where it held the object (its action 0 already holds the pre-grasp).
_ADROIT = ("robot=adroit", "lifted_tracking_scale=1.0", "coarse_tracking_scale=1.0", "effort_scale=0.0",
           "object_weight=0.2", "object_weight_samples=1000000", "grip_scale=1.0", "held_init=0.25")
# Plus the grasp levers that work without muscles (the Adroit has no demonstrated joints, so no reference states):
# a quarter of the resets on 10 levels toward a synthesised grasp (v2: its tendons and finger collisions; v1 breaks
# both on the Adroit) under the reverse curriculum, the pose term toward that grasp, the lift bonus only off the table.
_ADROIT_GRASP = _ADROIT + ("grasp_init=0.25", "grasp_target=synthesised", "grasp_synthesis=v2", "grasp_levels=10",
                           "grasp_schedule=frontier", "grasp_pose_scale=1.0", "lift_off_table=true")
# And the arm the MyoHand recipe shaped-grasp-arm gives: TCDM's arm servos trail the references' motion by 4-20 cm
# (a scripted carry never lifts), the stiff ones by 2-8.5 cm (the same script carries the mug 55.6 cm up); action 0
# then reaches the grasp's arm while the object rests and carries it along the reference (docs/adroit.md).
_ADROIT_GRASP_ARM = _ADROIT_GRASP + ("adroit_arm=stiff", "arm_action=grasp")
# And stiffer fingers (kp 10 capped at 1 N m: the scripted grasp then throws the duck 10.9 cm up where TCDM's kp-1
# fingers lift it 0.5 cm), with the MyoHand default's in-range carry and exploration (the arm's std 0.05, all annealed
# to 0.05 from 1M samples). Screened on duck-lift: it holds the duck still from 164k samples (docs/adroit.md).
_ADROIT_GRIP = _ADROIT_GRASP_ARM + ("adroit_fingers=stiff", "arm_path=in-range")
# And action 0 a grasp that has been tried: the hand closes on its grasp (hand_action=grasp) moved by a simulated
# close-and-lift (grasp_synthesis=v6), on the elliptic cone with friction 1.5 (the contacts on which the scripted
# pinch holds the duck through the carry, and the first Adroit learner carried it; docs/adroit.md).
_ADROIT_GRIP_LIFT = _ADROIT_GRIP + ("contact_model=elliptic-friction1.5", "hand_action=grasp", "grasp_synthesis=v6")
# Exploration small enough that the noisy policy still carries as action 0 does: white noise of std 0.2 / 0.05 on
# the hand / arm actions takes the flashlight off the table 1 step per episode where action 0 carries it 36, std
# 0.02 / 0.002 keeps 17 (the duck 54 of 54); the std capped there throughout (docs/adroit.md, "Lift-tested grasps").
_QUIET_CARRY_PPO = _REACH_PPO_ANNEALED + ("log_std_init=-3.9", "arm_log_std_init=-6.2", "final_log_std=-3.9")

RECIPES: dict[str, Recipe] = {r.name: r for r in (
    Recipe("paper", "the paper's PPO and reward (TCDM where it is silent) on myodex's physics defaults"),
    Recipe("paper-myosuite", "the paper's exact setup: 'paper' on the scene as myosuite ships it",
           env=MYOSUITE_SCENE),
    Recipe("start", "paper PPO and reward from a still start: muscles holding the (repaired) pre-grasp at "
                    "action 0, a quarter of the shoulder action range", env=_START),
    Recipe("shaped", "'start' plus reference-state init (half the resets), demonstrated hand-pose term, "
                     "lifted-phase tracking, no effort cost", env=_SHAPED),
    Recipe("shaped-harder", "'shaped' with 4x the PPO updates per sample (Lattice-like lr, clip, lambda, gamma)",
           env=_SHAPED, ppo=_HARDER_UPDATES),
    Recipe("annealed", "'shaped-harder' with the exploration std annealed from 0.2 to 0.05 over the first 1M "
                       "samples, so the mean action keeps the grip the noisy policy learned",
           env=_SHAPED, ppo=_ANNEALED),
    Recipe("annealed-late", "'annealed' with the decay starting at 0.5M samples (0.2 until then, 0.05 from 1.5M)",
           env=_SHAPED, ppo=_ANNEALED_LATE),
    Recipe("sac-shaped", "SAC (0.25 updates per sample, learned entropy) on the 'shaped' reward, start and initial "
                         "states: the off-policy learner the MyoHand literature solves tasks with in 1-3M samples",
           env=_SHAPED, algorithm="sac"),
    Recipe("tqc-shaped", "'sac-shaped' with TQC's truncated quantile critics (sb3-contrib)", env=_SHAPED, algorithm="tqc"),
    Recipe("crossq-shaped", "'sac-shaped' with CrossQ (sb3-contrib: batch-normalised critics without a target "
                            "network, a 1024-1024 critic, learning rate 1e-3)", env=_SHAPED, algorithm="crossq",
           off_policy=_CROSSQ),
    Recipe("annealed-on-success", "'shaped-harder' until an evaluation's stochastic S reaches 0.8, then the "
                                  "exploration std annealed from 0.2 to 0.05 over 0.5M samples",
           env=_SHAPED, ppo=_ANNEALED_ON_SUCCESS),
    Recipe("shaped-light", "'shaped-harder' with a lift curriculum: the object at 20% of its weight, back to 100% "
                           "linearly over the first 1M samples (evaluations always at full weight)",
           env=_LIGHT, ppo=_HARDER_UPDATES),
    Recipe("shaped-light-coarse", "'shaped-light' plus a broad position-tracking term, exp(-10 |dp|) with weight 1, "
                                  "so following a long reference motion pays before the object is within 1 cm",
           env=_LIGHT_COARSE, ppo=_HARDER_UPDATES),
    Recipe("shaped-reach", "'shaped-light-coarse' with the shoulder's whole range (arm_action_scale=1) and its initial "
                           "exploration std cut to 0.05, as still at the start as a quarter of the range at 0.2",
           env=_REACH, ppo=_REACH_PPO),
    Recipe("shaped-grasp", "'shaped-reach' plus a broad hand-pose term, exp(-|q_hand - q_demonstrated(t)|) with "
                           "weight 1, toward the demonstrated grasp clipped into the joint ranges",
           env=_GRASP, ppo=_REACH_PPO),
    Recipe("shaped-grasp-init", "'shaped-reach' with a quarter of the resets at t = 0 part of the way from the "
                                "pre-grasp to the demonstrated grasp of the last resting frame (out of the object)",
           env=_GRASP_INIT, ppo=_REACH_PPO),
    Recipe("shaped-long", "'shaped-reach' with training episodes that go on however far the object is from its "
                          "target (within 2 m; the hand still within 25 cm of it); evaluation keeps the paper's 25 cm",
           env=_LONG, ppo=_REACH_PPO),
    Recipe("shaped-grip", "'shaped-reach' plus a grip term: 1 while the thumb and two fingers touch the object "
                          "(half with one finger, 0 without the thumb), from MuJoCo contact sensors",
           env=_GRIP, ppo=_REACH_PPO),
    Recipe("shaped-held", "'shaped-reach' with a quarter of the training resets at states where its own episodes "
                          "held the object up along a lifted reference (the last 256 per task)",
           env=_HELD, ppo=_REACH_PPO),
    Recipe("shaped-grasp-all", "'shaped-reach' with every grasp lever: a quarter of the resets each near a "
                               "synthesised grasp (thumb and two fingers on the object), where its own episodes "
                               "held the object off the table, at reference states and at the pre-grasp; the grip "
                               "term; the lift bonus only off the table; training episodes that go on when the "
                               "reference leaves",
           env=_GRASP_ALL, ppo=_REACH_PPO),
    Recipe("shaped-grasp-frontier", "'shaped-grasp-all' with 10 start levels toward the grasp and a reverse "
                                    "curriculum over them: most near-grasp starts at the lowest level the policy "
                                    "already lifts from and the two below it",
           env=_GRASP_FRONTIER, ppo=_REACH_PPO),
    Recipe("shaped-grasp-pose", "'shaped-grasp-frontier' plus a pose term toward the synthesised grasp those "
                                "starts lead to, exp(-|q_hand - q_grasp|): paid for closing the hand from the pre-grasp",
           env=_GRASP_POSE, ppo=_REACH_PPO),
    Recipe("shaped-grasp-arm", "'shaped-grasp-pose' with the shoulder's action 0 reaching the synthesised (v2) grasp's "
                               "arm while the object rests and carrying it along the reference from there; no "
                               "reference-state starts", env=_GRASP_ARM, ppo=_REACH_PPO),
    Recipe("shaped-grasp-arm-annealed", "'shaped-grasp-arm' with the exploration std annealed from 0.2 to 0.05 "
                                        "between 1M and 2M samples, once the object is lifted at full weight",
           env=_GRASP_ARM, ppo=_REACH_PPO_ANNEALED),
    Recipe("shaped-grasp-arm-on-carry", "'shaped-grasp-arm-annealed' with the decay started once the noisy policy "
                                        "carries the object (off the table on half the reference's lifted frames)",
           env=_GRASP_ARM, ppo=_REACH_PPO_ON_CARRY),
    Recipe("shaped-grasp-arm-led", "'shaped-grasp-arm-annealed' with action 0's arm path led by the shoulder servos' "
                                   "lag (velocity feed-forward), so that the arm at action 0 keeps up with fast motions",
           env=_GRASP_ARM_LED, ppo=_REACH_PPO_ANNEALED),
    Recipe("shaped-grasp-arm-in-range", "'shaped-grasp-arm-annealed' with action 0's arm carry solved inside the arm's "
                                        "joint ranges, the held object's position first, where the rigid carry "
                                        "leaves them", env=_GRASP_ARM_IN_RANGE, ppo=_REACH_PPO_ANNEALED),
    Recipe("shaped-grasp-arm-in-range-led", "'shaped-grasp-arm-in-range' with that in-range arm path led by the "
                                            "shoulder servos' lag (velocity feed-forward), its grasps from synthesis v5",
           env=_GRASP_ARM_IN_RANGE_LED, ppo=_REACH_PPO_ANNEALED),
    Recipe("crossq-grasp-arm-in-range-led", "the default's environment and reward ('shaped-grasp-arm-in-range-led') "
                                            "learned by CrossQ as in 'crossq-shaped': the off-policy lever on "
                                            "today's levers", env=_GRASP_ARM_IN_RANGE_LED, algorithm="crossq",
           off_policy=_CROSSQ),
    Recipe("adroit-shaped", "the Adroit with the levers that need no muscles or demonstrated joints: lifted-phase and "
                            "broad tracking, no effort, the lift curriculum, the grip term, restarts where it held "
                            "the object; shaped-harder's PPO updates", env=_ADROIT, ppo=_HARDER_UPDATES),
    Recipe("adroit-grasp", "'adroit-shaped' with starts on the way to a synthesised grasp (v2) under the reverse "
                           "curriculum, the pose term toward that grasp and the lift bonus only off the table",
           env=_ADROIT_GRASP, ppo=_HARDER_UPDATES),
    Recipe("adroit-grasp-arm", "'adroit-grasp' on the stiff arm servos (adroit_arm=stiff), with action 0's arm reaching "
                               "the synthesised grasp's arm while the object rests and carrying it along the reference",
           env=_ADROIT_GRASP_ARM, ppo=_HARDER_UPDATES),
    Recipe("adroit-grip", "'adroit-grasp-arm' on stiffer, torque-capped finger servos (adroit_fingers=stiff) with the "
                          "MyoHand default's in-range carry and exploration decay", env=_ADROIT_GRIP,
           ppo=_REACH_PPO_ANNEALED),
    Recipe("adroit-grip-lift", "'adroit-grip' with a lift-tested grasp at action 0: the hand closes on it "
                               "(hand_action=grasp, grasp_synthesis=v6), on the elliptic cone with friction 1.5",
           env=_ADROIT_GRIP_LIFT, ppo=_REACH_PPO_ANNEALED),
    Recipe("adroit-grip-lift-quiet", "'adroit-grip-lift' with quiet exploration, std 0.02 on the hand's actions and "
                                     "0.002 on the arm's, not decayed: 0.2 / 0.05 breaks the lift-tested carries, "
                                     "this keeps them (docs/adroit.md)", env=_ADROIT_GRIP_LIFT + _STEP_4MS,
           ppo=_QUIET_CARRY_PPO),
    Recipe("adroit-plan", "'adroit-grasp-arm' from a behaviour clone of an open-loop plan of each task (myodex plan: "
                          "CEM from the pre-grasp, the +0.2 finger-flexion bias), exploration std 0.05 around it",
           env=_ADROIT_GRASP_ARM, ppo=_HARDER_UPDATES + ("log_std_init=-3.0",), plan_demonstrations=True),
    Recipe("shaped-follow", "'shaped-harder' with the shoulder's action 0 carrying the hand along the reference "
                            "object motion (arm_action=object) instead of holding the pre-grasp; no reference-state init",
           env=_FOLLOW, ppo=_HARDER_UPDATES),
    Recipe("shaped-sde", "'shaped-harder' with gSDE exploration: noise correlated across muscles (a linear map of the "
                         "policy's features) and held for 8 steps, redrawn then", env=_SHAPED, ppo=_SDE),
    Recipe("shaped-sde-light", "'shaped-sde' with the lift curriculum of 'shaped-light': held, correlated noise on a "
                               "light object lifts it in half the episodes before any learning "
                               "(benchmarks/exploration_lift.py)", env=_LIGHT, ppo=_SDE),
)}
# The default recipe of each robot; a user's --recipe always wins. The MyoHand's is the best of the study
# (docs/learning.md, "Twenty-eighth session"): from scratch, one set of settings, on the corrected object masses at a
# 4 ms step it solves 7 of the panel's 8 runs (two seeds each; det S >= 0.8 with lifted S >= 0.5 at 1.06M / 1.60M
# samples on duck-lift, 1.31M / 1.27M on stamp-stamp1, 1.23M / 2.42M on mug-drink3, 1.80M on cup-drink1's seed 1; not
# its seed 0), where 'shaped-grasp-arm-in-range' (the default before, the same without the lead) solved 6 (not
# duck-lift's and cup-drink1's seed 1) and 'shaped-grasp-arm-annealed' (the rigid carry) 5. The Adroit's is the only
# Adroit recipe that has solved tasks (docs/adroit.md, "Lift-tested grasps"): from scratch mouse-lift at 1.80M and
# flashlight-lift at 1.64M samples, both unseen tcdm26 tasks, where 'paper' and every earlier 'adroit-*' recipe held
# the objects still; and it fine-tunes the AdroitDex prior onto mouse-lift at 1.23M.
DEFAULT_RECIPES = {"myohand": "shaped-grasp-arm-in-range-led", "adroit": "adroit-grip-lift-quiet"}
DEFAULT_RECIPE = DEFAULT_RECIPES["myohand"]


def default_recipe(env_overrides: Sequence[str] = ()) -> str:
    """The default recipe of the robot that ``env_overrides`` (``--env`` / ``--robot`` options) select."""
    robot = apply_overrides(EnvConfig(), [o for o in env_overrides if o.partition("=")[0].strip() == "robot"]).robot
    return DEFAULT_RECIPES[robot]


def get_recipe(name: str) -> Recipe:
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; choose one of {sorted(RECIPES)} (`myodex recipes` lists them)")
    return RECIPES[name]
