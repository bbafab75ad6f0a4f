description: Show a partner through the building, change its model, its colour, its transparency; a colour change re-runs nothing else.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: mark it and box it"
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "7"}, {agent: perspective, partner_id: "7"}, {agent: asset_management, partner_id: "7"}]}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92, category: suv, colour: red}}
      - {tool: measure_box, args: {partner_id: "7", length_m: 4.7, width_m: 1.9, height_m: 1.7}}
      - {tool: choose_asset, args: {partner_id: "7", description: red SUV}}
  - user: show me car 7 through the building
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: view_change, partner_id: "7"}, {agent: foreground_rendering, partner_id: "7"}]}
      - {tool: compute_view, args: {partner_id: "7"}}
      - {tool: set_render_style, args: {partner_id: "7", see_through: true}}
    expect:
      executed: [compute_view, set_render_style, render_partners]
      not_executed: [stitch_surround_view, place_partner_gps, measure_box]
      partners: {"7": {see_through: true, view: not_null, color: red}}
      reply: [through]
  - user: use the milk truck model for it
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: asset_management, partner_id: "7"}]}
      - {tool: choose_asset, args: {partner_id: "7", description: milk truck}}
    expect:
      executed: [choose_asset, render_partners]
      partners: {"7": {asset: cesium_milk_truck, category: suv, see_through: true}}  # the reported kind stays
  - user: make it blue
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: asset_management, partner_id: "7"}]}
      - {tool: set_colour, args: {partner_id: "7", colour: blue}}
    expect:
      executed: [set_colour, render_partners]
      tool_calls_count: 2
      not_executed: [stitch_surround_view, place_partner_gps, measure_box, compute_view]
      partners: {"7": {color: blue, asset: cesium_milk_truck}}
      reply: [blue, cannot be repainted]
  - user: more transparent
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering, partner_id: "7"}]}
      - {tool: set_render_style, args: {partner_id: "7", opacity_change: -0.2}}
    expect:
      executed: [set_render_style, render_partners]
      partners: {"7": {opacity: 0.8}}
  - user: a bit more transparent
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering, partner_id: "7"}]}
      - {tool: set_render_style, args: {partner_id: "7", opacity_change: -0.1}}
    expect:
      executed: [set_render_style, render_partners]
      partners: {"7": {opacity: 0.7, color: blue}}
  - user: use the truck model
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: asset_management, partner_id: "7"}]}
      - {tool: choose_asset, args: {partner_id: "7", description: truck}}
    expect:
      executed: [choose_asset, render_partners]
      partners: {"7": {asset: truck, opacity: 0.7}}
