description: Remove one of two partners by its id.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: mark it and box it"
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "7"}, {agent: perspective, partner_id: "7"}, {agent: asset_management, partner_id: "7"}]}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92}}
      - {tool: measure_box, args: {partner_id: "7", length_m: 4.7, width_m: 1.9, height_m: 1.7}}
      - {tool: choose_asset, args: {partner_id: "7", description: red SUV}}
  - user: Car 12 is a black van at 39.95716, 116.31058, heading 277 degrees
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "12"}, {agent: perspective, partner_id: "12"}, {agent: asset_management, partner_id: "12"}]}
      - {tool: place_partner_gps, args: {partner_id: "12", lat: 39.95716, lon: 116.31058, heading_deg: 277, category: van, colour: black}}
      - {tool: measure_box, args: {partner_id: "12"}}
      - {tool: choose_asset, args: {partner_id: "12", description: black van}}
    expect:
      partner_ids: ["7", "12"]
  - user: remove car 12
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "12"}]}
      - {tool: remove_partner, args: {partner_id: "12"}}
    expect:
      executed: [remove_partner]
      partner_ids: ["7"]
      reply: [removed car 12]
      artifacts: [composite]
