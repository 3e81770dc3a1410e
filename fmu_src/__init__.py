"""The FMU slaves (pythonfmu ``Fmi2Slave`` subclasses) of building_sway.

Thin adapters between FMI 2.0 co-simulation and the model core (``building_sway.params``,
``profile``, ``model``, ``sway``): they register their variables from the parameter
dataclasses, do no work in ``__init__`` (pythonfmu instantiates the slave at build time), and
keep every piece of state in the FMU-state hooks.

Files
-----
cable_car_slave.py, building_sway_slave.py
    The slaves of the CableCar and BuildingSway FMUs, each listed in the FMU catalogue
    (``building_sway/fmu/catalogue.py``); the scripts pythonfmu builds are generated from
    it by the build (``building_sway/fmu/bundle.py``).
slave_base.py
    Behaviour common to both: lifecycle checks, error reporting, FMU state,
    completion of the model description.
build_config.py
    Build-time settings (number of rope modes), rewritten in every FMU.

``building_sway.fmu.build_fmus`` bundles the slaves and the model core into one package with a
build-unique name inside each FMU's resources; see that module for why.
"""
