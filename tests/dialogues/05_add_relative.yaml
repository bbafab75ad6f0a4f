description: Add a partner by its offset from the ego; it gets the next free id, its category's size, a box and a model.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: add a white sedan 30 m ahead and 5 m to the left
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "1"}, {agent: perspective, partner_id: "1"}, {agent: asset_management, partner_id: "1"}]}
      - {tool: place_partner_relative, args: {partner_id: "1", ahead_m: 30, left_m: 5, category: sedan, colour: white}}
      - {tool: measure_box, args: {partner_id: "1"}}
      - {tool: choose_asset, args: {partner_id: "1", description: white sedan}}
    expect:
      executed: [place_partner_relative, measure_box, choose_asset]
      partners:
        "1": {ego_xyz: [30.0, 5.0, 0.0], visible: true, pixel: not_null, boxed: true, asset: sedan, color: white,
              length_m: 4.7, camera: front_left}
  - user: put a red bus 12 m behind and 3.5 m to the right
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "2"}, {agent: perspective, partner_id: "2"}, {agent: asset_management, partner_id: "2"}]}
      - {tool: place_partner_relative, args: {partner_id: "2", ahead_m: -12, left_m: -3.5, category: bus, colour: red}}
      - {tool: measure_box, args: {partner_id: "2"}}
      - {tool: choose_asset, args: {partner_id: "2", description: red bus}}
    expect:
      executed: [place_partner_relative, measure_box, choose_asset]
      partner_ids: ["1", "2"]
      partners: {"2": {ego_xyz: [-12.0, -3.5, 0.0], asset: bus, boxed: true}}
