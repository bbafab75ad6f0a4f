description: A new stitch (another method) makes every measurement stale, so the partners are re-measured and re-boxed (derived steps, no LLM).
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: mark it and box it"
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92, category: suv, colour: red}}
      - {tool: measure_box, args: {partner_id: "7", length_m: 4.7, width_m: 1.9, height_m: 1.7}}
      - {tool: choose_asset, args: {partner_id: "7", description: red SUV}}
  - user: show me car 7 through the building
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: view_change, partner_id: "7"}, {agent: foreground_rendering, partner_id: "7"}]}}
      - {tool: compute_view, args: {partner_id: "7"}}
      - {tool: set_render_style, args: {partner_id: "7", see_through: true}}
  - user: stitch the sample street again with the identity method
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street, method: identity}}
    expect:
      executed: [stitch_surround_view, locate_partner, measure_box, compute_view, render_partners]
      not_executed: [choose_asset, set_render_style]
      partners: {"7": {boxed: true, see_through: true, color: red, asset: suv}}
  - user: "Partner car 7 is a red SUV at 39.95715, 116.31071, heading 92 degrees"
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "7"}, {agent: perspective, partner_id: "7"}, {agent: asset_management, partner_id: "7"}]}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95715, lon: 116.31071, heading_deg: 92, category: suv, colour: red}}
      - {tool: measure_box, args: {partner_id: "7"}}
      - {tool: choose_asset, args: {partner_id: "7", description: red SUV}}
    expect:
      executed: [place_partner_gps, measure_box, choose_asset, compute_view, render_partners]
      partners: {"7": {length_m: 4.7}}
