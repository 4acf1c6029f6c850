"""An environment stepped in a process of its own, so that a learner's update can overlap it.

On one core, a step of ``pmdc train`` is the environment's step followed by SAC's gradient
update. The environment's part is the two MuJoCo arms, the delay channel and, for the PMDC
methods, the ensemble's prediction and gradient step; the update is the larger part. An
:class:`EnvProcess` runs the environment from :func:`pmdc.make_env` in a second process: the
learner sends the action (:meth:`EnvProcess.step_async`), runs its update while the other core
steps the environment, then collects the transition (:meth:`EnvProcess.step_wait`). Python
threads cannot do this: a thread stepping the environment holds the interpreter lock through its
Python code and stalls the update (measured: no gain).

Everything the environment learns stays in its process; :meth:`EnvProcess.call` runs a function
on it there, which is how checkpoints read and restore the PMDC ensemble.
"""

from __future__ import annotations

import multiprocessing
import pickle
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, TypeVar

import numpy as np

from pmdc.make import make_env

Result = TypeVar("Result")


def _send(connection: Connection, message: Any) -> None:
    """Send ``message`` pickled by the standard pickler.

    ``Connection.send`` would use PyTorch's, which moves a tensor's storage into shared memory
    in place, from under the NumPy views that the ensemble's predictions read: they would then
    read freed memory (seen as NaN predictions after the first checkpoint).
    """
    connection.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))


def _receive(connection: Connection) -> Any:
    return pickle.loads(connection.recv_bytes())


def _serve(connection: Connection, make_kwargs: dict[str, Any]) -> None:
    """The environment process: build the environment, then answer requests until told to stop."""
    import signal

    from pmdc.learning.nets import fast_cpu_settings

    # Ctrl-C reaches the whole process group: the learner handles it and closes this process.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    fast_cpu_settings()
    env = None
    try:
        env = make_env(**make_kwargs)
        _send(connection, ("ok", (env.observation_space, env.action_space)))
        while True:
            try:
                command, payload = _receive(connection)
            except EOFError:  # the learner's process has gone
                return
            if command == "close":
                return
            try:
                _send(connection, ("ok", _answer(env, command, payload)))
            except Exception as error:  # the learner re-raises it
                _send(connection, ("error", _picklable(error)))
    except Exception as error:
        _send(connection, ("error", _picklable(error)))
    finally:
        if env is not None:
            env.close()


def _answer(env: Any, command: str, payload: Any) -> Any:
    if command == "step":
        return env.step(payload)
    if command == "reset":
        return env.reset(seed=payload)
    if command == "call":
        function, args = payload
        return function(env, *args)
    raise ValueError(f"unknown request {command!r}")


def _get_learn(env: Any) -> bool | None:
    return getattr(env, "learn", None)


def _set_learn(env: Any, value: bool) -> None:
    env.learn = value


def _picklable(error: Exception) -> Exception:
    """``error`` itself if it crosses a pipe, else a RuntimeError with its traceback."""
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError("".join(traceback.format_exception(error)))
    return error


def check_can_start() -> None:
    """Raise ``ValueError`` where no :class:`EnvProcess` can start: in a daemonic process."""
    if multiprocessing.current_process().daemon:
        raise ValueError(
            "parallel_env cannot be used in a daemonic process (such as a pmdc reproduce "
            "worker), which may not start the environment's process"
        )


class EnvProcess:
    """:func:`pmdc.make_env`'s environment, in its own process.

    It has the gymnasium ``reset``/``step`` interface, the spaces and the PMDC wrapper's
    ``learn`` switch, so :func:`pmdc.experiments.evaluation.evaluate` drives it like a local
    environment.
    Errors raised in the environment are raised again here.

    Args:
        env_id, delay, method, seed, pmdc_kwargs, env_kwargs: as :func:`pmdc.make_env`.

    Raises:
        ValueError: in a daemonic process (a ``pmdc reproduce`` worker), which cannot start one.

    Example:
        >>> env = EnvProcess("pmdc/LocalRemotePointMass-v0", delay="paper-90-130", seed=0)
        >>> observation, _ = env.reset(seed=0)
        >>> env.step_async(env.action_space.sample())
        >>> len(env.step_wait())  # observation, reward, terminated, truncated, info
        5
        >>> env.close()
    """

    def __init__(
        self,
        env_id: str,
        *,
        delay: str = "none",
        method: str = "sac",
        seed: int | None = None,
        pmdc_kwargs: dict[str, Any] | None = None,
        **env_kwargs: Any,
    ) -> None:
        check_can_start()
        make_kwargs = {
            "env_id": env_id,
            "delay": delay,
            "method": method,
            "seed": seed,
            "pmdc_kwargs": pmdc_kwargs,
            **env_kwargs,
        }
        context = multiprocessing.get_context("spawn")
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(child, make_kwargs), daemon=True)
        self._process.start()
        child.close()
        self._pending = False
        try:
            self.observation_space, self.action_space = self._receive()
        except BaseException:
            self.close()
            raise

    def _receive(self) -> Any:
        try:
            status, value = _receive(self._connection)
        except EOFError:
            self._process.join(timeout=5)
            raise RuntimeError(
                f"the environment process exited (exit code {self._process.exitcode}); its "
                "error is printed above (a script that starts one needs an "
                "`if __name__ == '__main__':` guard, as multiprocessing's spawn does)"
            ) from None
        if status == "error":
            raise value
        return value

    def _start(self, command: str, payload: Any) -> None:
        if self._pending:
            raise RuntimeError("a step is in flight: call step_wait() first")
        _send(self._connection, (command, payload))

    def _request(self, command: str, payload: Any) -> Any:
        self._start(command, payload)
        return self._receive()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """``env.reset(seed=seed)`` in the environment's process."""
        if options is not None:
            raise ValueError(f"options must be None for an EnvProcess, got {options!r}")
        result: tuple[np.ndarray, dict[str, Any]] = self._request("reset", seed)
        return result

    def step_async(self, action: np.ndarray) -> None:
        """Start ``env.step(action)``; collect it with :meth:`step_wait`."""
        self._start("step", np.asarray(action))
        self._pending = True

    def step_wait(self) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The result of the step :meth:`step_async` started."""
        if not self._pending:
            raise RuntimeError("no step is in flight: call step_async() first")
        self._pending = False
        result: tuple[np.ndarray, float, bool, bool, dict[str, Any]] = self._receive()
        return result

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """``env.step(action)``, waiting for it."""
        self.step_async(action)
        return self.step_wait()

    @property
    def learn(self) -> bool | None:
        """The PMDC wrapper's ``learn`` switch; ``None`` for the other methods."""
        return self.call(_get_learn)

    @learn.setter
    def learn(self, value: bool) -> None:
        self.call(_set_learn, bool(value))

    def call(self, function: Callable[..., Result], *args: Any) -> Result:
        """``function(env, *args)`` in the environment's process (a module-level function)."""
        result: Result = self._request("call", (function, args))
        return result

    def close(self) -> None:
        """Stop the environment's process (idempotent)."""
        if self._process.is_alive():
            try:
                if self._pending:  # collect the step in flight; its result, or error, is moot
                    self._pending = False
                    _receive(self._connection)
                _send(self._connection, ("close", None))
            except Exception:  # closing after a failure must not hide that failure
                pass
            self._process.join(timeout=10)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join()
        self._connection.close()


def on_env(env: Any, function: Callable[..., Result], *args: Any) -> Result:
    """``function(env, *args)``, in the environment's own process when ``env`` is an EnvProcess."""
    if isinstance(env, EnvProcess):
        return env.call(function, *args)
    return function(env, *args)
