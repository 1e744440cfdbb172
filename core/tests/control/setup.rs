//! The lab's setup on the rig plant: the rig effects' toggles, live, in the link and across systems.

use lab_core::lab::{Lab, Setup};
use lab_core::sim::rig::{RigEffect, RigEffects};
use lab_core::sim::PlantMode;
use lab_core::systems::System;

#[test]
fn rig_effects_toggle_live_travel_in_the_link_and_carry_over_to_the_other_system() {
    let mut lab = Lab::new();
    assert!(lab.rig_effects().is_none());
    assert!(lab.set_rig_effect(RigEffect::Amplifier, false).is_err(), "only on the rig plant");
    lab.set_plant_mode(PlantMode::Rig).unwrap();
    let full = RigEffects::for_system(System::Furuta);
    assert_eq!(lab.rig_effects(), Some(&full), "the committed configuration by default");
    assert!(lab.setup().plant.actuation_delay);
    lab.advance(0.2);
    let q = lab.state().q;
    lab.set_rig_effect(RigEffect::Amplifier, false).unwrap();
    assert_eq!(lab.state().q, q, "the state is kept");
    let rig = *lab.rig_effects().unwrap();
    for e in RigEffect::ALL {
        assert_eq!(rig.is_on(e), e != RigEffect::Amplifier, "{}", e.id());
    }
    assert_eq!(lab.plant().rig().unwrap().effects.deadband_v, 0.0, "the plant was rebuilt with it off");
    let f = lab.setup().to_fragment();
    assert!(f.contains("plant.mode=rig") && f.contains("plant.rig.deadband_v=0"), "{f}");
    assert!(!f.contains("plant.rig.tilt_rad"), "only the toggles that differ are written: {f}");
    assert_eq!(&Setup::from_fragment(&f).unwrap(), lab.setup());

    // Leaving the rig plant and coming back keeps the toggles; links off the rig plant leave them out.
    lab.set_plant_mode(PlantMode::Realistic).unwrap();
    assert!(lab.rig_effects().is_none() && !lab.setup().to_fragment().contains("plant.rig"));
    lab.set_plant_mode(PlantMode::Rig).unwrap();
    assert_eq!(lab.rig_effects(), Some(&rig));

    // Switching system: what is off stays off, at the other system's magnitudes.
    lab.set_system(System::Cartpole).unwrap();
    assert_eq!(lab.setup().plant.mode, PlantMode::Rig);
    let c = *lab.rig_effects().unwrap();
    assert!(!c.is_on(RigEffect::Amplifier) && c.is_on(RigEffect::Tilt));
    assert_eq!(c.tilt_rad, RigEffects::for_system(System::Cartpole).tilt_rad);
    lab.set_rig_effect(RigEffect::Inertia, true).unwrap();
    assert!(!lab.rig_effects().unwrap().is_on(RigEffect::Inertia), "the IP02's rig has no such effect");

    lab.set_all_rig_effects(false).unwrap();
    assert!(RigEffect::ALL.iter().all(|e| !lab.rig_effects().unwrap().is_on(*e)));
    let f = lab.setup().to_fragment();
    assert_eq!(&Setup::from_fragment(&f).unwrap(), lab.setup(), "{f}");
    lab.set_all_rig_effects(true).unwrap();
    assert_eq!(lab.rig_effects(), Some(&RigEffects::for_system(System::Cartpole)));
    assert!(!lab.setup().to_fragment().contains("plant.rig"), "all on: nothing to write");
}
