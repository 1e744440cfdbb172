//! The plant a Table I cell runs on (`Table1Config::plant_config`).

use lab_core::eval::table1::Table1Config;
use lab_core::sim::rig::RigEffect;
use lab_core::sim::rig::RigEffects;
use lab_core::sim::PlantMode;
use lab_core::systems::System;

/// The ablation switch: on the `rig` plant a cell with `rig_only` runs that one effect (on the
/// seed's unit), every other effect off; without it, the committed configuration.
#[test]
fn table1_rig_only_switches_on_one_effect_of_the_seeds_unit() {
    for system in [System::Furuta, System::Cartpole] {
        let mut config = Table1Config::tiny(system, PlantMode::Rig, 7);
        let committed = RigEffects::for_system(system);
        let all = config.plant_config(system, PlantMode::Rig);
        assert_eq!(all.rig, RigEffects { unit_seed: 7, ..committed });
        assert_eq!(all.rig.unit_seed, 7);
        config.rig_only = Some(Vec::new());
        let none = config.plant_config(system, PlantMode::Rig);
        assert!(RigEffect::ALL.iter().all(|&e| !none.rig.is_on(e)), "{system:?}");
        for effect in RigEffect::ALL {
            config.rig_only = Some(std::vec![effect]);
            let only = RigEffects { unit_seed: 7, ..RigEffects::only(system, effect) };
            let cell = config.plant_config(system, PlantMode::Rig);
            let rig = &cell.rig;
            assert_eq!(*rig, only, "{effect:?}");
            for other in RigEffect::ALL {
                // (The IP02's committed configuration has no unmodelled inertia: docs/rig-plant.md.)
                let expected = other == effect && committed.is_on(effect);
                assert_eq!(rig.is_on(other), expected, "{system:?}: only {effect:?}, {other:?}");
            }
        }
    }
}
