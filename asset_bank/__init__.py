"""asset_bank"""
