"""The mobile-base interface.

Contract: ``await open()`` connects; ``await set_velocity(vx, vy, omega)`` sets the
body-frame velocity (m/s, m/s, rad/s), which the caller must repeat at a fixed
rate (a real Robotino stops after 200 ms without a command); ``await state()``
returns a :class:`~robotapp.common.types.BaseState`; ``await stop()`` commands zero
velocity at once; ``await close()`` stops and disconnects. A failure raises
:class:`~robotapp.drivers.errors.DriverError`. Only the motion governor calls
``set_velocity``.

Optional capability, declared with its default: :attr:`status_text`, a real base's
link state in one line for ``STATUS=`` and ``robotapp doctor`` (None: nothing to report).
"""

from __future__ import annotations

import abc

from robotapp.common.types import BaseState


class MobileBase(abc.ABC):
    """A velocity-controlled mobile base with odometry and a bumper."""

    async def open(self) -> None:  # noqa: B027 - optional hook: most bases need no connect step
        """Connect to the base."""

    @abc.abstractmethod
    async def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Command body-frame velocity vx, vy (m/s) and omega (rad/s)."""

    @abc.abstractmethod
    async def state(self) -> BaseState:
        """The latest odometry pose, measured velocity, bumper contact and stamp."""

    async def stop(self) -> None:
        """Command zero velocity now."""
        await self.set_velocity(0.0, 0.0, 0.0)

    async def close(self) -> None:
        """Stop and disconnect. Idempotent."""
        await self.stop()

    @property
    def status_text(self) -> str | None:
        """The link state ("ok", "reconnecting: ...") of a base with a link, or None."""
        return None
