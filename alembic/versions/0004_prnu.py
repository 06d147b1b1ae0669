"""prnu: sensor fingerprints of units, their references' residuals, unit scores

Revision ID: 0004_prnu
Revises: 0003_containers
Create Date: 2026-12-17
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy import Text  # noqa: F401  (rendered inside JSONB(astext_type=Text()))
from sqlalchemy.dialects import postgresql

revision: str = '0004_prnu'
down_revision: str | None = '0003_containers'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table('lensprint_prnu_fingerprints',
    sa.Column('id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), autoincrement=True, nullable=False),
    sa.Column('camera_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=False),
    sa.Column('algorithm_version', sa.String(length=64), nullable=False),
    sa.Column('sensor_rows', sa.Integer(), nullable=False),
    sa.Column('sensor_cols', sa.Integer(), nullable=False),
    sa.Column('crop_rows', sa.Integer(), nullable=False),
    sa.Column('crop_cols', sa.Integer(), nullable=False),
    sa.Column('n_references', sa.Integer(), nullable=False),
    sa.Column('n_flat', sa.Integer(), nullable=False),
    sa.Column('fingerprint_blob', sa.LargeBinary(), nullable=False),
    sa.Column('quality', sa.JSON().with_variant(postgresql.JSONB(astext_type=Text()), 'postgresql'), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), server_default=sa.text('(CURRENT_TIMESTAMP)'), nullable=False),
    sa.ForeignKeyConstraint(['camera_id'], ['lensprint_cameras.id'], name=op.f('fk_lensprint_prnu_fingerprints_camera_id_lensprint_cameras')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_lensprint_prnu_fingerprints'))
    )
    with op.batch_alter_table('lensprint_prnu_fingerprints', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_lensprint_prnu_fingerprints_camera_id'), ['camera_id'], unique=False)

    op.create_table('lensprint_prnu_references',
    sa.Column('id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), autoincrement=True, nullable=False),
    sa.Column('camera_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=False),
    sa.Column('file_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=False),
    sa.Column('algorithm_version', sa.String(length=64), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('reason', sa.Text(), nullable=True),
    sa.Column('kind', sa.String(length=16), nullable=True),
    sa.Column('quarter_turns', sa.Integer(), nullable=True),
    sa.Column('sensor_rows', sa.Integer(), nullable=True),
    sa.Column('sensor_cols', sa.Integer(), nullable=True),
    sa.Column('crop_rows', sa.Integer(), nullable=True),
    sa.Column('crop_cols', sa.Integer(), nullable=True),
    sa.Column('residual_blob', sa.LargeBinary(), nullable=True),
    sa.Column('intensity_blob', sa.LargeBinary(), nullable=True),
    sa.Column('saturated_fraction', sa.Float(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), server_default=sa.text('(CURRENT_TIMESTAMP)'), nullable=False),
    sa.ForeignKeyConstraint(['camera_id'], ['lensprint_cameras.id'], name=op.f('fk_lensprint_prnu_references_camera_id_lensprint_cameras')),
    sa.ForeignKeyConstraint(['file_id'], ['lensprint_evidence_files.id'], name=op.f('fk_lensprint_prnu_references_file_id_lensprint_evidence_files')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_lensprint_prnu_references')),
    sa.UniqueConstraint('camera_id', 'file_id', 'algorithm_version', name=op.f('uq_lensprint_prnu_references_camera_id_file_id_algorithm_version'))
    )
    with op.batch_alter_table('lensprint_prnu_references', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_lensprint_prnu_references_camera_id'), ['camera_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_lensprint_prnu_references_file_id'), ['file_id'], unique=False)

    op.create_table('lensprint_unit_matches',
    sa.Column('id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), autoincrement=True, nullable=False),
    sa.Column('case_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=False),
    sa.Column('file_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=False),
    sa.Column('algorithm_version', sa.String(length=64), nullable=False),
    sa.Column('status', sa.String(length=32), nullable=False),
    sa.Column('reason', sa.Text(), nullable=True),
    sa.Column('predicted_camera_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=True),
    sa.Column('best_pce', sa.Float(), nullable=True),
    sa.Column('flags', sa.JSON().with_variant(postgresql.JSONB(astext_type=Text()), 'postgresql'), nullable=False),
    sa.Column('details', sa.JSON().with_variant(postgresql.JSONB(astext_type=Text()), 'postgresql'), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), server_default=sa.text('(CURRENT_TIMESTAMP)'), nullable=False),
    sa.ForeignKeyConstraint(['case_id'], ['lensprint_cases.id'], name=op.f('fk_lensprint_unit_matches_case_id_lensprint_cases')),
    sa.ForeignKeyConstraint(['file_id'], ['lensprint_evidence_files.id'], name=op.f('fk_lensprint_unit_matches_file_id_lensprint_evidence_files')),
    sa.ForeignKeyConstraint(['predicted_camera_id'], ['lensprint_cameras.id'], name=op.f('fk_lensprint_unit_matches_predicted_camera_id_lensprint_cameras')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_lensprint_unit_matches')),
    sa.UniqueConstraint('case_id', 'file_id', 'algorithm_version', name=op.f('uq_lensprint_unit_matches_case_id_file_id_algorithm_version'))
    )
    with op.batch_alter_table('lensprint_unit_matches', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_lensprint_unit_matches_case_id'), ['case_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_lensprint_unit_matches_file_id'), ['file_id'], unique=False)



def downgrade() -> None:
    with op.batch_alter_table('lensprint_unit_matches', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_lensprint_unit_matches_file_id'))
        batch_op.drop_index(batch_op.f('ix_lensprint_unit_matches_case_id'))

    op.drop_table('lensprint_unit_matches')
    with op.batch_alter_table('lensprint_prnu_references', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_lensprint_prnu_references_file_id'))
        batch_op.drop_index(batch_op.f('ix_lensprint_prnu_references_camera_id'))

    op.drop_table('lensprint_prnu_references')
    with op.batch_alter_table('lensprint_prnu_fingerprints', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_lensprint_prnu_fingerprints_camera_id'))

    op.drop_table('lensprint_prnu_fingerprints')
