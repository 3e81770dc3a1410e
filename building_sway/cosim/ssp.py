"""System descriptions in SSP 1.0: the ``SystemStructure.ssd`` file and ``.ssp`` archives.

SSP 1.0 is "System Structure and Parameterization", Modelica Association 2019 (namespaces
:data:`NS`). The package is cut in four: the data model (:mod:`.ssp_model`, frozen
dataclasses), reading (:mod:`.ssp_parse`), flattening nested systems (:mod:`.ssp_flatten`)
and writing (:mod:`.ssp_write`); units are :mod:`building_sway.cosim.units`. This module is
the API: every name of ``__all__`` is importable from here, plus :func:`read_ssd` and
:class:`SourceReader`, which find the files of an archive, a folder or a plain ``.ssd``.

What is read (and written back by :func:`ssd_xml`, ``parse_ssd(ssd_xml(d)) == d``):

* ``ssd:Component`` (FMUs, ``implementation`` any or CoSimulation), its ``ssd:Connectors``
  with the types ``ssc:Real`` (``unit``), ``ssc:Integer``, ``ssc:Boolean``,
  ``ssc:String``, ``ssc:Enumeration`` (``name``, which must be an ``ssd:Enumerations``
  entry) and ``ssc:Binary`` (``mime-type``);
* ``ssd:ParameterBindings``: inline ``ssv:ParameterSet`` or ``source="x.ssv"`` (relative
  to the ``.ssd``, inside an archive, a folder or next to a plain ``.ssd``; a missing file
  names the component and the file), with ``prefix`` prepended to the names; values
  ``ssv:Real`` (``unit``), ``ssv:Integer``, ``ssv:Boolean``, ``ssv:String``,
  ``ssv:Enumeration`` (the item name, and the enumeration ``name`` when given: checked),
  ``ssv:Binary`` (hex -> bytes). Later bindings override earlier ones and a system's
  bindings override its elements' (SSP 1.0); a parameter set's own ``ssv:Units`` and
  ``ssv:Enumerations`` join the tables (a name defined twice differently is refused);
* ``ssd:Connection`` with ``ssc:LinearTransformation``, ``ssc:BooleanMappingTransformation``,
  ``ssc:IntegerMappingTransformation``, ``ssc:EnumerationMappingTransformation`` (MapEntry
  source/target) and ``suppressUnitConversion``; the transformation must fit the declared
  connector types, enumeration mappings the items of declared enumerations, and declared
  units must convert (unless suppressed);
* ``ssd:Units`` (``ssc:Unit``/``ssc:BaseUnit``) and ``ssd:Enumerations``;
* nested ``ssd:System`` elements with their connectors, connections and bindings:
  flattened (components named ``"sub.comp"``, connections through system connectors
  resolved and composed; :mod:`.ssp_flatten`); the top-level system's connectors and its
  connections to components are kept (:attr:`SystemDescription.connectors`,
  :attr:`SystemDescription.system_connections`);
* ``ssd:DefaultExperiment`` ``startTime``/``stopTime`` and OSP's fixed step
  (``osp:FixedStepAlgorithm/@baseStepSize`` in an ``ssc:Annotation`` of type
  ``com.opensimulationplatform``).

Order of transformation and unit conversion (SSP 1.0 schema, ``ssc:LinearTransformation``:
"conversions based on different units are performed, unless prevented by
suppressUnitConversion, prior to the application of the linear transformation"; the
mapping transformations keep a value without an entry unchanged)::

    end = transformation(convert(start unit -> end unit, start))

Warned about, in :attr:`SystemDescription.warnings`, naming the element and where it is
(they change no value the master computes):

* graphics: ``ssd:ElementGeometry``, ``ssd:ConnectorGeometry``, ``ssd:ConnectionGeometry``,
  ``ssd:SystemGeometry``, ``ssd:GraphicalElements``;
* ``ssc:Annotation`` of any type except OSP's fixed step, ``ssd:SignalDictionaries``,
  an ``ssd:SignalDictionaryReference`` no connection touches, inline parameter content
  other than ``ssv:ParameterSet``, any unknown element;
* names a system binding gives that match nothing (SSP: ignored), values bound to system
  connectors that feed no component, system connectors connected to nothing or not fed
  (their components keep the start values), units neither defined nor common.

Refused with a :class:`~building_sway.errors.SystemFileError` (honouring them wrongly would
change the results): ``ssd:ParameterMapping`` (renames and transforms parameters),
connections to an ``ssd:SignalDictionaryReference`` (signals routed by dictionary), a
parameter binding of another type than ``application/x-ssp-parameter-set`` or with
``sourceBase="component"``, components that are not FMUs (e.g. nested ``.ssp``/``.ssd``)
or ask for ModelExchange, ``inout`` connectors on systems, chains through system
connectors whose transformations and units cannot be composed into one connection, and
every inconsistency (duplicate names, undefined enumerations or items, units of different
dimensions, a system connector fed twice, ...).

This module only parses and writes; whether a system fits the FMUs it names is checked by
:func:`building_sway.cosim.system.load_system`.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from ..archives import extract_member, open_archive, read_member
from ..errors import SystemFileError
from .ssp_model import (
    FMU_TYPE, KINDS, NS, SSD_NAME, TYPES, BaseUnit, BooleanMappingTransformation,
    ComponentSpec, ConnectionSpec, ConnectorSpec, EnumerationMappingTransformation,
    EnumerationType, IntegerMappingTransformation, LinearTransformation, ParameterValue,
    SystemDescription, Transformation,
)
from .ssp_parse import parse_ssd
from .ssp_write import ssd_xml, write_ssp

__all__ = ["NS", "FMU_TYPE", "ConnectorSpec", "ParameterValue", "ComponentSpec",
           "ConnectionSpec", "SystemDescription", "parse_ssd", "read_ssd", "ssd_xml",
           "write_ssp", "SSD_NAME", "SourceReader", "TYPES", "KINDS", "LinearTransformation",
           "BooleanMappingTransformation", "IntegerMappingTransformation",
           "EnumerationMappingTransformation", "Transformation", "EnumerationType",
           "BaseUnit"]


def read_ssd(path: str | os.PathLike) -> tuple[SystemDescription, "SourceReader"]:
    """Read a system from an ``.ssp`` archive, a folder holding ``SystemStructure.ssd``,
    or an ``.ssd`` file.

    Returns
    -------
    (SystemDescription, SourceReader)
        The description and an object that locates its files (FMUs, ``.ssv``).

    Raises
    ------
    SystemFileError
        The path does not exist, is not an SSP archive, or holds no ``SystemStructure.ssd``.
    """
    reader = SourceReader(path)
    data = reader.read(reader.ssd_name, f"the system structure of {reader.label}")
    desc = parse_ssd(data, read_file=reader.read, where=reader.label)
    return desc, reader


class SourceReader:
    """Access to the files of an SSP: members of a zip archive, or files next to an ``.ssd``.

    Paths are relative to the ``.ssd`` (SSP 1.0 section 3: relative URIs); absolute paths
    and ``file:`` URIs are accepted for plain ``.ssd`` files.
    """

    def __init__(self, path: str | os.PathLike):
        path = Path(path)
        self.path = path
        self.label = str(path)
        if not path.exists():
            raise SystemFileError(f"system file {str(path)!r} does not exist")
        self.archive: zipfile.ZipFile | None = None
        self.ssd_name = SSD_NAME
        if path.is_dir():
            self.base = path
        elif zipfile.is_zipfile(path):
            self.archive = open_archive(path, self.label)
            self.base = None
            if SSD_NAME not in self.archive.namelist():
                raise SystemFileError(f"{self.label} is an archive without {SSD_NAME}")
        else:
            self.base = path.parent
            self.ssd_name = path.name

    def _member(self, rel: str) -> str:
        rel = rel[2:] if rel.startswith("./") else rel
        return rel

    def exists(self, rel: str) -> bool:
        """Whether the file ``rel`` is present."""
        if self.archive is not None:
            return self._member(rel) in self.archive.namelist()
        return self.local_path(rel).is_file()

    def local_path(self, rel: str) -> Path:
        """The file ``rel`` of a folder or ``.ssd`` (not for archives)."""
        if rel.startswith("file:"):
            from urllib.parse import unquote, urlparse

            return Path(unquote(urlparse(rel).path))
        p = Path(rel)
        return p if p.is_absolute() else self.base / p

    def read(self, rel: str, what: str) -> bytes:
        """The bytes of ``rel``; ``SystemFileError`` naming ``what`` if it is missing."""
        if not self.exists(rel):
            where = f"the archive {self.label}" if self.archive is not None else \
                f"{self.local_path(rel)}"
            raise SystemFileError(f"{what}: file {rel!r} is missing ({where})")
        if self.archive is not None:
            return read_member(self.archive, rel, self.label)
        return self.local_path(rel).read_bytes()

    def extract(self, rel: str, dest: Path) -> Path:
        """A local file for ``rel``: the file itself, or a copy extracted into ``dest``."""
        if self.archive is None:
            return self.local_path(rel)
        return extract_member(self.archive, rel, dest, self.label)

    def close(self) -> None:
        """Close the archive (if any)."""
        if self.archive is not None:
            self.archive.close()
            self.archive = None
