import json, sys
sys.path.insert(0,'/work/main')
from lifefish_addon.core.params import FishParams, save_preset
def mk(name, desc, **groups):
    d = FishParams().to_dict(); d['actuator']['max_speed']=0.2; d['senses']['view_range']=0.15; d['name']=name; d['description']=desc
    for g, kv in groups.items(): d[g].update(kv)
    return FishParams.from_dict(d)
calm_free = [[0.15,0.35,0.50,0.00],[0.20,0.30,0.50,0.00],[0.15,0.35,0.50,0.00],[0.20,0.30,0.50,0.00]]
calm_tgt  = [[0.70,0.05,0.10,0.15],[0.70,0.05,0.10,0.15],[0.70,0.05,0.10,0.15],[0.70,0.05,0.10,0.15]]
burst_free= [[0.30,0.35,0.15,0.20],[0.30,0.35,0.15,0.20],[0.30,0.30,0.20,0.20],[0.45,0.30,0.10,0.15]]
burst_tgt = [[0.65,0.05,0.10,0.20],[0.65,0.05,0.10,0.20],[0.65,0.05,0.10,0.20],[0.70,0.05,0.10,0.15]]
calm = dict(selection=dict(free_matrix=calm_free, target_matrix=calm_tgt), brake=dict(b_v=2.0, b_w=2.0))
burst = dict(selection=dict(free_matrix=burst_free, target_matrix=burst_tgt), brake=dict(b_v=12.0, b_w=4.0))
P = {
 'p1': mk('P1', 'Paper pattern 1: no sudden speed changes, no complex turns; turns only at the walls and shuttles across the tank.',
          selection=calm['selection'], brake=calm['brake'], accelerate=dict(force=0.0012, a_theta=3.0, a_phi=1.0)),
 'p2': mk('P2', 'Paper pattern 2: no sudden speed changes, but complex turns: changes direction often, not only at walls.',
          selection=calm['selection'], brake=calm['brake'], accelerate=dict(force=0.0012, a_theta=10.0, a_phi=60.0, body_radius=0.025)),
 'p3': mk('P3', 'Paper pattern 3: sudden accelerations and stops, no complex turns.',
          selection=burst['selection'], brake=burst['brake'], accelerate=dict(force=0.004, a_theta=3.0, a_phi=1.0)),
 'p4': mk('P4', 'Paper pattern 4: sudden accelerations and stops with complex turns; rated most life-like.',
          selection=burst['selection'], brake=burst['brake'], accelerate=dict(force=0.004, a_theta=10.0, a_phi=40.0)),
}
P['sapphire_devil'] = mk('Sapphire Devil', 'Chrysiptera cyanea, about 6.5 cm: moves like P4 (bursts, stops and varied turns) with small individual differences.',
          selection=burst['selection'], brake=burst['brake'], accelerate=dict(force=0.004, a_theta=10.0, a_phi=40.0),
          individual=dict(variety=0.15))
for k, v in P.items(): save_preset(v, f'/work/main/presets/{k}.json')
