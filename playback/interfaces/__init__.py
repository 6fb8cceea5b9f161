"""The interfaces that run in the control loop, one module each, found by name.

An interface only says what to do each tick (``Preview``, ``Execute`` or
``Track``; see ``playback.ControlLoop``); the loop does the rest. A new
interface is one module in this package (or an entry point of the
``spiralkit.interfaces`` group): a class with ``name``, ``n_weights``,
``begin``, ``step``, ``settings`` and a ``from_scene(scene, **options)``
constructor, registered with ``@register_interface``. ``pipeline play
--interface`` and the study read this registry.
"""

from __future__ import annotations

from dictionary.plugins import Registry
from playback._errors import PlaybackError

__all__ = [
    "interface_class",
    "make_interface",
    "register_interface",
    "registered_interfaces",
    "unregister_interface",
]

_REGISTRY: Registry[type] = Registry(
    __name__,
    __path__,
    "spiralkit.interfaces",
    key=lambda cls: cls.name,  # type: ignore[attr-defined]
    first=("spiral", "direct"),
)


def register_interface(cls: type) -> type:
    """Class decorator: make an interface selectable by its ``name``.

    Parameters
    ----------
    cls : type

    Returns
    -------
    type
    """
    return _REGISTRY.register(cls)


def registered_interfaces() -> dict[str, type]:
    """Every registered interface class by name (the package's modules are imported on first use).

    Returns
    -------
    dict of str to type
    """
    return _REGISTRY.items()


def unregister_interface(name: str) -> None:
    """Remove the interface registered as ``name``, if any (a test's or a session's own).

    Parameters
    ----------
    name : str
    """
    _REGISTRY.unregister(name)


def __getattr__(name: str):
    if name == "INTERFACES":
        return registered_interfaces()
    raise AttributeError(name)


def interface_class(name: str) -> type:
    """The registered interface class ``name``; PlaybackError naming the registered ones otherwise.

    Parameters
    ----------
    name : str

    Returns
    -------
    type
    """
    known = registered_interfaces()
    if name not in known:
        raise PlaybackError(
            f"no interface {name!r}",
            field="`interface`",
            hint=f"choose one of {', '.join(sorted(known))}",
        )
    return known[name]


def make_interface(name: str, scene, **options):
    """The registered interface ``name`` for a scene; options it does not take are ignored.

    Parameters
    ----------
    name : str
    scene : PlaybackScene
    **options
        Passed to the interface's ``from_scene``.

    Returns
    -------
    Interface
    """
    return interface_class(name).from_scene(scene, **options)  # type: ignore[attr-defined]
