"""The SB3 side of an `implementation: sb3` run (see `panda_rl.sb3_train`): builds
stable-baselines3's learner from the run spec, trains it episode by episode on our env and
saves or restores everything it needs to go on (model and optimisers, replay or rollout
buffer, VecNormalize statistics, RNG states, counters)."""

import io
import os
import pickle
import random
import sys
import time

import numpy as np
import torch
from stable_baselines3 import PPO, SAC, TD3, HerReplayBuffer
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper, VecNormalize

from panda_rl import _core, sb3_replay
from panda_rl.env import TRAIN_STREAM, PandaGoalEnv

ACTIVATIONS = {
    "relu": torch.nn.ReLU,
    "tanh": torch.nn.Tanh,
    "elu": torch.nn.ELU,
    "leaky_relu": torch.nn.LeakyReLU,
    "silu": torch.nn.SiLU,
    "gelu": torch.nn.GELU,
}
# Far more steps than any run takes: the run ends by episodes (Finished), not by SB3's count.
NO_LIMIT = 2**62
ROLLOUT_FIELDS = ("observations", "actions", "rewards", "returns", "episode_starts", "values",
                  "log_probs", "advantages", "pos", "full", "generator_ready")


class TrainEnv(PandaGoalEnv):
    """The training env: the k-th reset after episode `done` uses the task seed of training
    episode done + k, whatever seed SB3 passes."""

    def __init__(self, task, run_seed, done, **kwargs):
        super().__init__(task, seed=run_seed, **kwargs)
        self.run_seed, self.next_episode = run_seed, done

    def reset(self, *, seed=None, options=None):
        self.next_episode += 1
        task_seed = _core.derive_seed(self.run_seed, TRAIN_STREAM, self.next_episode)
        return super().reset(options={"task_seed": task_seed})


class EpisodeHook(VecEnvWrapper):
    """Sums each training episode and hands it to `on_end` when the next action comes (after
    SB3 stored and trained on its last transition)."""

    def __init__(self, venv, on_end, kill_point):
        super().__init__(venv)
        self.on_end, self.kill_point = on_end, kill_point
        self.ret, self.length, self.pending = 0.0, 0, None

    def reset(self):
        self.ret, self.length = 0.0, 0
        return self.venv.reset()

    def flush(self):
        if self.pending is not None:
            ended, self.pending = self.pending, None
            self.on_end(*ended)

    def step_async(self, actions):
        self.flush()
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.ret += float(rewards[0])
        self.length += 1
        self.kill_point("train_step")
        if dones[0]:
            self.pending = (self.ret, self.length, bool(infos[0].get("is_success", False)))
            self.ret, self.length = 0.0, 0
        return obs, rewards, dones, infos


class ResumableRolloutBuffer(DictRolloutBuffer):
    """PPO's buffer, which keeps a restored partial rollout through the next reset()."""

    keep_once = False

    def reset(self):
        if self.keep_once:
            self.keep_once = False
            return
        super().reset()


def _learner(base, trainer):
    """`base` with its updates' losses and gradient steps reported to `trainer`."""

    class Learner(base):
        def train(self, *args, **kwargs):
            if base is PPO:
                opt = self.policy.optimizer
                step = opt.step

                def counted(*a, **k):
                    trainer.ppo_steps += 1
                    return step(*a, **k)

                opt.step = counted
                try:
                    super().train(*args, **kwargs)
                finally:
                    del opt.step
                loss = self.logger.name_to_value.get("train/loss")
            else:
                super().train(*args, **kwargs)
                loss = self.logger.name_to_value.get("train/critic_loss")
            if loss is not None:
                trainer.losses.append(float(loss))

        if base is PPO:

            def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps):
                # A restored partial rollout collects only what it lacks.
                if rollout_buffer.keep_once:
                    n_rollout_steps -= rollout_buffer.pos
                return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)

    Learner.__name__ = base.__name__
    return Learner


class Trainer:
    def __init__(self, start, send, stop_requested, kill_point, finished):
        self.start, self.send = start, send
        self.stop_requested, self.kill_point, self.Finished = stop_requested, kill_point, finished
        spec = start["spec"]
        self.spec, self.hp, self.algo = spec, dict(spec["hyperparameters"]), spec["algorithm"]
        if spec.get("achieved_goal_in_observation"):
            raise ValueError("achieved_goal_in_observation is not available to SB3 runs (SB3's "
                             "policies already see the achieved goal, part of the dict "
                             "observation)")
        if spec.get("goal_in_observation"):
            raise ValueError("goal_in_observation is not available to SB3 runs (its env is the "
                             "gymnasium goal env, whose observation is a dict)")
        self.episode = start["episode"]
        self.losses, self.ppo_steps = [], 0
        threads = int(os.environ.get("PANDA_RL_TORCH_THREADS", "1") or 1)
        torch.set_num_threads(max(1, threads))
        env_kw = dict(max_steps=spec["max_steps"], eps=spec["eps"], gripper=spec["gripper"],
                      reward=spec.get("reward", "zero_one"),
                      success_ends_episode=spec.get("success_ends_episode", True))
        self.eval_env = PandaGoalEnv(spec["task"], seed=spec["seed"], **env_kw)
        make = lambda: TrainEnv(spec["task"], spec["seed"], self.episode, **env_kw)  # noqa: E731
        self.hook = EpisodeHook(DummyVecEnv([make]), self.episode_end, kill_point)
        self.vecnorm = None
        env = self.hook
        if self.hp["normalize"]:
            self.vecnorm = VecNormalize(self.hook, norm_obs=True, norm_reward=False,
                                        clip_obs=10.0, gamma=self.hp["gamma"])
            env = self.vecnorm
        self.env = env
        self.model = self.build() if start["resume"] is None else self.restore(start["resume"])

    def sb3_kwargs(self):
        hp = dict(self.hp)
        del hp["normalize"]
        pk = dict(hp.pop("policy_kwargs") or {})
        if "activation_fn" in pk:
            pk["activation_fn"] = ACTIVATIONS[pk["activation_fn"]]
        hp["policy_kwargs"] = pk
        if self.algo == "ppo":
            hp["rollout_buffer_class"] = ResumableRolloutBuffer
            return hp
        if isinstance(hp["train_freq"], list):
            hp["train_freq"] = tuple(hp["train_freq"])
        if hp.pop("replay_buffer_class") == "HerReplayBuffer":
            hp["replay_buffer_class"] = HerReplayBuffer
        else:
            hp["replay_buffer_kwargs"] = None
        noise = hp.pop("action_noise")
        if noise is not None:
            dim = self.env.action_space.shape[0]
            cls = NormalActionNoise if noise["type"] == "normal" else OrnsteinUhlenbeckActionNoise
            hp["action_noise"] = cls(np.zeros(dim), noise["sigma"] * np.ones(dim))
        return hp

    def cls(self):
        return _learner({"td3": TD3, "sac": SAC, "ppo": PPO}[self.algo], self)

    def build(self):
        # SB3 seeds numpy's legacy generator, which takes 32 bits.
        return self.cls()("MultiInputPolicy", self.env, seed=self.spec["seed"] % 2**32,
                          device="cpu", verbose=0, **self.sb3_kwargs())

    def restore(self, path):
        with open(path, "rb") as f:
            state = pickle.load(f)
        model = self.cls().load(io.BytesIO(state["model"]), env=self.env, device="cpu")
        if self.algo == "ppo":
            buf = model.rollout_buffer
            for k, v in state["rollout"].items():
                setattr(buf, k, v)
            buf.keep_once = buf.pos > 0
            self.ppo_steps = state["ppo_steps"]
        else:
            model.replay_buffer = sb3_replay.unpack(state["replay"])
            if isinstance(model.replay_buffer, HerReplayBuffer):
                model.replay_buffer.set_env(model.get_env())
        if self.vecnorm is not None:
            self.vecnorm.obs_rms, self.vecnorm.ret_rms, self.vecnorm.returns = state["vecnorm"]
        rng = state["rng"]
        random.setstate(rng["python"])
        np.random.set_state(rng["numpy"])
        torch.set_rng_state(rng["torch"])
        model.action_space.np_random.bit_generator.state = rng["action_space"]
        if state["episode"] != self.episode:
            raise ValueError(f"the state is of episode {state['episode']}, the run's checkpoint "
                             f"of episode {self.episode}")
        return model

    def save(self):
        m = self.model
        f = io.BytesIO()
        m.save(f)
        state = {
            "model": f.getvalue(),
            "episode": self.episode,
            "ppo_steps": self.ppo_steps,
            "rng": {
                "python": random.getstate(),
                "numpy": np.random.get_state(),
                "torch": torch.get_rng_state(),
                "action_space": m.action_space.np_random.bit_generator.state,
            },
            "vecnorm": None if self.vecnorm is None else
            (self.vecnorm.obs_rms, self.vecnorm.ret_rms, self.vecnorm.returns),
        }
        if self.algo == "ppo":
            state["rollout"] = {k: getattr(m.rollout_buffer, k) for k in ROLLOUT_FIELDS}
        else:
            state["replay"] = sb3_replay.pack(m.replay_buffer)
        out = self.start["state_out"]
        with open(out + ".part", "wb") as f:
            pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
            f.flush()
            os.fsync(f.fileno())
        os.replace(out + ".part", out)
        self.kill_point("state_written")

    def checkpoint(self):
        self.save()
        self.send(type="checkpoint", episode=self.episode)
        reply = sys.stdin.readline().strip()
        if reply != "ok":
            raise RuntimeError(f"the runner did not take the checkpoint (it said {reply!r})")

    def gradient_steps(self):
        return self.ppo_steps if self.algo == "ppo" else int(self.model._n_updates)

    def exploration(self):
        m = self.model
        if self.algo == "ppo":
            return float(torch.exp(m.policy.log_std).mean()) if hasattr(m.policy, "log_std") \
                else float("nan")
        if self.algo == "sac":
            if getattr(m, "log_ent_coef", None) is not None:
                return float(torch.exp(m.log_ent_coef.detach()).item())
            return float(m.ent_coef_tensor.item())
        if m.num_timesteps < m.learning_starts:
            return 1.0  # uniform random actions, as ours reports
        noise = m.action_noise
        return float(np.mean(noise._sigma)) if noise is not None else 0.0

    def evaluate(self):
        spec, k = self.spec, self.spec["eval"]["episodes"]
        rnd = self.episode // spec["eval"]["every"]
        started = time.perf_counter()
        successes, ret, length = 0, 0.0, 0
        for i in range(k):
            seed = _core.derive_seed(spec["seed"], "eval-env", rnd * k + i)
            obs, _ = self.eval_env.reset(options={"task_seed": seed})
            while True:
                batch = {key: v[None] for key, v in obs.items()}
                if self.vecnorm is not None:
                    batch = self.vecnorm.normalize_obs(batch)
                action, _ = self.model.predict(batch, deterministic=True)
                obs, r, terminated, truncated, info = self.eval_env.step(action[0])
                ret += r
                length += 1
                if terminated or truncated:
                    successes += bool(info["is_success"])
                    break
            self.kill_point("eval_episode")
        self.send(type="eval", episode=self.episode, success_rate=successes / k,
                  mean_return=ret / k, mean_length=length / k,
                  seconds=time.perf_counter() - started)

    def should_stop(self):
        until = self.start["until"]
        return self.stop_requested() or (until is not None and self.episode >= until)

    def episode_end(self, ret, length, success):
        self.episode += 1
        seconds = time.perf_counter() - self.t0
        loss = float(np.mean(self.losses)) if self.losses else None
        self.losses = []
        self.send(type="train", episode=self.episode, success=success, **{"return": ret},
                  length=length, exploration=self.explored, mean_loss=loss,
                  gradient_steps=self.gradient_steps(), seconds=seconds)
        spec = self.spec
        if self.episode % spec["eval"]["every"] == 0:
            self.evaluate()
        final = self.episode >= spec["episodes"]
        stopping = not final and self.should_stop()
        if final or stopping or self.episode % spec["checkpoint_every"] == 0:
            self.checkpoint()
        if final or stopping:
            raise self.Finished("done" if final else "stopped")
        self.started()

    def started(self):
        """A training episode starts: its clock and its exploration (as ours, at its start)."""
        self.explored = self.exploration()
        self.t0 = time.perf_counter()

    def run(self, versions):
        self.send(type="ready", versions=versions)
        if self.episode >= self.spec["episodes"]:
            return "done"
        if self.should_stop():
            self.checkpoint()
            return "stopped"
        self.started()
        try:
            self.model.learn(total_timesteps=NO_LIMIT, reset_num_timesteps=self.episode == 0)
            self.hook.flush()
        except self.Finished as f:
            return f.state
        raise RuntimeError("SB3's learn() returned before the run's last episode")
