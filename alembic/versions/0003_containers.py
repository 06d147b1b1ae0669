"""containers

Revision ID: 0003_containers
Revises: 0002
Create Date: 2026-12-17

Containers (disk images, archives) as evidence; a case item's container, its
deleted and carved flags and inode.
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy import Text  # noqa: F401  (rendered inside JSONB(astext_type=Text()))
from sqlalchemy.dialects import postgresql

revision: str = '0003_containers'
down_revision: str | None = '0002'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table('lensprint_containers',
    sa.Column('id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), autoincrement=True, nullable=False),
    sa.Column('case_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=False),
    sa.Column('path', sa.Text(), nullable=False),
    sa.Column('kind', sa.String(length=16), nullable=False),
    sa.Column('sha256', sa.String(length=64), nullable=False),
    sa.Column('size_bytes', sa.BigInteger(), nullable=False),
    sa.Column('segments', sa.JSON().with_variant(postgresql.JSONB(astext_type=Text()), 'postgresql'), nullable=False),
    sa.Column('media_size_bytes', sa.BigInteger(), nullable=True),
    sa.Column('volume_system', sa.String(length=16), nullable=True),
    sa.Column('acquisition', sa.JSON().with_variant(postgresql.JSONB(astext_type=Text()), 'postgresql'), nullable=False),
    sa.Column('stored_md5', sa.String(length=32), nullable=True),
    sa.Column('stored_sha1', sa.String(length=40), nullable=True),
    sa.Column('verification', sa.String(length=24), nullable=False),
    sa.Column('verification_detail', sa.Text(), nullable=True),
    sa.Column('files_found', sa.Integer(), nullable=False),
    sa.Column('deleted_found', sa.Integer(), nullable=False),
    sa.Column('first_seen_at', sa.DateTime(timezone=True), server_default=sa.text('(CURRENT_TIMESTAMP)'), nullable=False),
    sa.Column('walked_at', sa.DateTime(timezone=True), nullable=True),
    sa.CheckConstraint('length(sha256) = 64 AND sha256 = lower(sha256)', name=op.f('ck_lensprint_containers_sha256_hex')),
    sa.ForeignKeyConstraint(['case_id'], ['lensprint_cases.id'], name=op.f('fk_lensprint_containers_case_id_lensprint_cases')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_lensprint_containers')),
    sa.UniqueConstraint('case_id', 'path', name=op.f('uq_lensprint_containers_case_id_path'))
    )
    with op.batch_alter_table('lensprint_containers', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_lensprint_containers_case_id'), ['case_id'], unique=False)

    with op.batch_alter_table('lensprint_case_items', schema=None) as batch_op:
        batch_op.add_column(sa.Column('container_id', sa.BigInteger().with_variant(sa.Integer(), 'sqlite'), nullable=True))
        batch_op.add_column(sa.Column('deleted', sa.Boolean(), server_default=sa.false(), nullable=False))
        batch_op.add_column(sa.Column('inode', sa.BigInteger(), nullable=True))
        batch_op.add_column(sa.Column('carved', sa.Boolean(), server_default=sa.false(), nullable=False))
        batch_op.create_index(batch_op.f('ix_lensprint_case_items_container_id'), ['container_id'], unique=False)
        batch_op.create_foreign_key(batch_op.f('fk_lensprint_case_items_container_id_lensprint_containers'), 'lensprint_containers', ['container_id'], ['id'])



def downgrade() -> None:
    with op.batch_alter_table('lensprint_case_items', schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f('fk_lensprint_case_items_container_id_lensprint_containers'), type_='foreignkey')
        batch_op.drop_index(batch_op.f('ix_lensprint_case_items_container_id'))
        batch_op.drop_column('carved')
        batch_op.drop_column('inode')
        batch_op.drop_column('deleted')
        batch_op.drop_column('container_id')

    with op.batch_alter_table('lensprint_containers', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_lensprint_containers_case_id'))

    op.drop_table('lensprint_containers')
